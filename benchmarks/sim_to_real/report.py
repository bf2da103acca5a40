"""``results/sim_to_real.md`` and ``results/sim_to_real.png``, from ``results/sim_to_real.csv`` alone."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from benchmarks.experiments import store
from benchmarks.experiments.cells import METHODS, REPO

from .plan import (
    CURVE_SEVERITIES,
    CURVE_TASK,
    EVAL_SEED_BASE,
    FORCE_LIMIT_N,
    PAPER_METHODS,
    TABLE_GAP,
    TASKS,
    TRIALS,
    default_results,
    gap_label,
)

#: printed under the figure and in the page, so that a reader knows how to regenerate them
COMMAND = "python -m benchmarks.sim_to_real --report"


def command(results: Path) -> str:
    """:data:`COMMAND` for the page in ``results``: with ``--results`` unless that is the default folder."""
    results = results.resolve()
    if results == default_results().resolve():
        return COMMAND
    shown = results.relative_to(REPO) if results.is_relative_to(REPO) else results
    return f"python -m benchmarks.sim_to_real --results {shown} --report"


def _rows(rows: Sequence[dict[str, str]], method: str, task: str, gap: str) -> list[dict[str, str]]:
    return [r for r in rows if r["method"] == method and r["task"] == task and r["gap"] == gap]


def _rates(rows: Sequence[dict[str, str]], method: str, task: str, gap: str) -> list[float]:
    return [100.0 * float(r["success_rate"]) for r in _rows(rows, method, task, gap)]


def _cell_text(rates: list[float]) -> str:
    if not rates:
        return "pending"
    std = f" ± {np.std(rates):.1f}" if len(rates) > 1 else ""
    return f"{np.mean(rates):.1f}{std} ({len(rates)})"


def methods_in(rows: Sequence[dict[str, str]]) -> list[str]:
    present = {r["method"] for r in rows}
    return [*PAPER_METHODS, *sorted(m for m in present if m not in PAPER_METHODS)]


def table_markdown(rows: Sequence[dict[str, str]]) -> str:
    methods = methods_in(rows)
    head = "| task | " + " | ".join(f"{METHODS[m].label} (ours) | paper" if m in PAPER_METHODS else f"{METHODS[m].label}"
                                    for m in methods) + " |"
    cols = sum(2 if m in PAPER_METHODS else 1 for m in methods)
    lines = [head, "|---|" + "---|" * cols]
    for task in TASKS.values():
        cells = []
        for m in methods:
            planned = task.model == "square" or METHODS[m].fine_tune  # plan.all_cells: fine-tuned models of those only
            cells.append(_cell_text(_rates(rows, m, task.name, TABLE_GAP)) if planned else "-")
            if m in PAPER_METHODS:
                value = task.paper[PAPER_METHODS.index(m)]
                cells.append("-" if value is None else f"{value:g}")
        lines.append(f"| {task.label} (`{task.name}`) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def force_markdown(rows: Sequence[dict[str, str]]) -> str:
    lines = ["| method | trials | inserted % | success % | mean peak force (N) | largest cell mean (N) | rammed | faults |",
             "|---|---|---|---|---|---|---|---|"]
    for m in methods_in(rows):
        mine = [r for r in rows if r["method"] == m and r["gap"] == TABLE_GAP]
        if not mine:
            continue
        n = sum(int(r["trials"]) for r in mine)
        inserted = sum(float(r["inserted_rate"]) * int(r["trials"]) for r in mine) / n
        success = sum(float(r["success_rate"]) * int(r["trials"]) for r in mine) / n
        forces = [float(r["max_force_n"]) for r in mine]
        lines.append(f"| {METHODS[m].label} | {n} | {100 * inserted:.1f} | {100 * success:.1f} | {np.mean(forces):.2f} | "
                     f"{max(forces):.2f} | {sum(int(r['force_failures']) for r in mine)} | "
                     f"{sum(int(r['faults']) for r in mine)} |")
    return "\n".join(lines)


def curve_markdown(rows: Sequence[dict[str, str]]) -> str:
    gaps = [gap_label("default", s) for s in CURVE_SEVERITIES]
    lines = ["| method | " + " | ".join(f"x{s:g}" for s in CURVE_SEVERITIES) + " |", "|---|" + "---|" * len(gaps)]
    for m in methods_in(rows):
        lines.append(f"| {METHODS[m].label} | " + " | ".join(_cell_text(_rates(rows, m, CURVE_TASK, g)) for g in gaps) + " |")
    return "\n".join(lines)


def other_gaps_markdown(rows: Sequence[dict[str, str]]) -> str:
    """Tasks run at gaps besides the table's (``--gaps``), each with its table-gap row above them; empty if none."""
    curve_gaps = {gap_label("default", s) for s in CURVE_SEVERITIES}
    extra = sorted({(r["task"], r["gap"]) for r in rows if r["gap"] != TABLE_GAP
                    and not (r["task"] == CURVE_TASK and r["gap"] in curve_gaps)},
                   key=lambda tg: (list(TASKS).index(tg[0]) if tg[0] in TASKS else len(TASKS), tg))
    if not extra:
        return ""
    methods = methods_in(rows)
    lines = ["**Other gaps** (cells run with `--gaps`), each task's table row first:", "",
             "| task | gap | " + " | ".join(METHODS[m].label for m in methods) + " |", "|---|---|" + "---|" * len(methods)]
    for task in dict.fromkeys(t for t, _ in extra):
        label = TASKS[task].label if task in TASKS else task
        for gap in [TABLE_GAP, *(g for t, g in extra if t == task)]:
            cells = " | ".join(_cell_text(_rates(rows, m, task, gap)) for m in methods)
            lines.append(f"| {label} | `{gap}` | {cells} |")
    return "\n".join(lines) + "\n\n"


PAGE = """# Sim-to-real: the paper's Table II on the digital twin with a reality gap

Written by `{command}` from `sim_to_real.csv`; how to run and resume it, and what the gap is:
[docs/guide/sim_to_real.md]({guide}).

Every square-trained H = 20 model of the run's models folder (`models/` beside this page unless `--models` named
another; in `results/`, the simulation table's), deployed zero-shot through `PegReal-v0` (the discrete baseline
through its `DiscretePrimitives` wrapper, the velocity baseline through `PegRealVelocityEnv`) and
`peg-robot-server` on loopback onto the MuJoCo twin of each task's shape, with the `{gap}` reality gap; the
`(Trans)` rows deploy the models fine-tuned on that shape. {trials} deterministic trials per model, reset with
seeds {seed0}-{seed1} (disjoint from the training, tuning, curve and final-evaluation seeds). A trial succeeds
when the peg is in and its peak contact force stayed at or under the safety layer's {limit:g} N (the layer also
stops the arm on a reading above it: such a trial is a fault).

**Success %** (mean ± std over training seeds, the number of seeds in brackets; "pending": not run yet), beside
the paper's real-robot Table II (30 trials, one model per method):

{table}

The paper deploys models trained on a tighter square for the round peg and the connectors; this table has only
the square models, which the last three rows deploy on the twin's round peg and connector shapes.

**Contact forces** at the `{gap}` gap, over every row above that has run: "mean peak force" is the mean over
cells of each cell's mean of its per-trial peak force (the largest norm of the tared F/T force over a trial's
control periods); "rammed": trials that went in above {limit:g} N (failures); "faults": trials the safety layer
or the twin stopped.

{forces}

**Robustness** on the square: success % against the gap's severity (x0 is no gap, x1 the `default` preset, x2
twice its departure from the simulator; every perturbation scaled, `peg_envs.robots.reality_gap.gap_config`):

{curve}

{other}![sim-to-real]({png})

Regenerate the figure and this page: `{command}`.
"""


def write_page(path: Path, rows: Sequence[dict[str, str]], png_name: str) -> None:
    guide = os.path.relpath(REPO / "docs" / "guide" / "sim_to_real.md", path.parent.resolve())
    text = PAGE.format(command=command(path.parent), guide=guide, gap=TABLE_GAP, trials=TRIALS, seed0=EVAL_SEED_BASE,
                       seed1=EVAL_SEED_BASE + TRIALS - 1,
                       limit=FORCE_LIMIT_N, table=table_markdown(rows), forces=force_markdown(rows),
                       curve=curve_markdown(rows), other=other_gaps_markdown(rows), png=png_name)
    store.atomic_write_bytes(path, text.encode())


def write_figure(path: Path, rows: Sequence[dict[str, str]]) -> None:
    """Left: success per task at the table's gap, ours (bars, seed std) and the paper's (black ticks); right: success
    on the square against the gap's severity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = methods_in(rows)
    fig, (ax, ax_curve) = plt.subplots(1, 2, figsize=(14, 4.8), gridspec_kw={"width_ratios": [2, 1]})
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        for j, task in enumerate(TASKS.values()):
            x = j + (i - (len(methods) - 1) / 2) * width
            rates = _rates(rows, m, task.name, TABLE_GAP)
            if rates:
                ax.bar(x, np.mean(rates), width, yerr=np.std(rates), color=f"C{i}", label=METHODS[m].label if j == 0 else None,
                       capsize=2)
            paper = task.paper[PAPER_METHODS.index(m)] if m in PAPER_METHODS else None
            if paper is not None:
                ax.plot([x - width / 2, x + width / 2], [paper, paper], color="black", lw=2,
                        label="paper (real robot)" if (i, j) == (0, 0) else None)
        curve = [(s, _rates(rows, m, CURVE_TASK, gap_label("default", s))) for s in CURVE_SEVERITIES]
        curve = [(s, r) for s, r in curve if r]
        if curve:
            ax_curve.errorbar([s for s, _ in curve], [np.mean(r) for _, r in curve], yerr=[np.std(r) for _, r in curve],
                              color=f"C{i}", marker="o", capsize=2, label=METHODS[m].label)
    ax.set_xticks(range(len(TASKS)), [t.label for t in TASKS.values()], rotation=20)
    ax.set_ylabel(f"success % ({TRIALS} trials per model)")
    ax.set_ylim(0, 105)
    ax.set_title(f"zero-shot on the twin, '{TABLE_GAP}' gap")
    ax.legend(fontsize=7, loc="lower left")
    ax_curve.set_xlabel("gap severity (x the default preset)")
    ax_curve.set_ylim(0, 105)
    ax_curve.set_title(f"robustness: {CURVE_TASK}")
    if ax_curve.lines:
        ax_curve.legend(fontsize=7)
    fig.text(0.01, 0.01, f"regenerate: {command(path.parent)}", fontsize=7, color="gray")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    store.atomic_write_bytes(path, buffer.getvalue())


def write_report(csv_path: Path, md_path: Path, png_path: Path) -> None:
    rows = store.read_csv(csv_path)
    write_page(md_path, rows, png_path.name)
    write_figure(png_path, rows)
