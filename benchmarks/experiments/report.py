"""``results/paper_table.md``: the paper's table with our numbers beside it, regenerated from the CSVs.

The page's prose is ``report_template.md`` (a ``string.Template``); this module computes the numbers and the
table rows that fill it. The protocol is read from the rows where they tell it (budget, trials), so a report
written with other flags still describes the runs behind it.
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import figure, store, zoo
from .cells import (
    CURVE_SEED_BASE,
    EVAL_SEED_BASE,
    HEADLINE,
    METHODS,
    SEEDS,
    SHAPES,
    TRANSFER_HORIZON,
    Settings,
    method_seeds,
    seeds_text,
    velocity_step_duration,
)
from .curves import curve_points, robot_time_to

TEMPLATE = Path(__file__).with_name("report_template.md")

PAPER = {  # success %, (square, triangle, pentagon); the table "Mean success rate in the simulation over 5 random seeds"
    ("tsmpdqn", 10): (87.4, 70.8, 65.2),
    ("mpdqn", 10): (79.6, 60.8, 59.6),
    ("discrete", 10): (76.3, 64.3, 44.0),
    ("tsmpdqn", 20): (94.6, 88.2, 87.8),
    ("mpdqn", 20): (92.0, 82.4, 82.4),
    ("discrete", 20): (91.0, 83.6, 82.3),
    ("continuous", 20): (87.0, 66.7, 50.3),
}
PAPER_FINE_TUNE = {("tsmpdqn", "triangle"): 92.8, ("tsmpdqn", "pentagon"): 83.4,
                   ("mpdqn", "triangle"): 88.0, ("mpdqn", "pentagon"): 83.2}

Rows = list[dict[str, str]]


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample std over training seeds (std 0 for one seed)."""
    return float(np.mean(values)), (float(np.std(values, ddof=1)) if len(values) > 1 else 0.0)


def _side(diff: float) -> str:
    return "above" if diff > 0 else "below" if diff < 0 else "equal to"


def _statement(mean: float | None, std: float, n: int, paper: float | None) -> str:
    if n == 0 or mean is None:
        return "no runs yet"
    if paper is None:
        return ""
    diff = mean - paper
    text = f"{_side(diff)} the paper" + (f" by {abs(diff):.1f} points" if diff else "")
    if n > 1 and abs(diff) <= std:
        text += " (within one std over seeds)"
    return text


def _cell_values(rows: Rows, method: str, horizon: int, eval_env: str, strategy: str) -> dict[int, float]:
    return {int(r["seed"]): 100 * float(r["success_rate"]) for r in rows
            if r["method"] == method and r["horizon"] == str(horizon) and r["eval_env"] == eval_env
            and r["strategy"] == strategy}


def _fmt(values: dict[int, float], paper: float | None) -> str:
    n = len(values)
    mean, std = mean_std(list(values.values())) if n else (None, 0.0)
    ours = f"{mean:.1f} ± {std:.1f}" if mean is not None else "-"
    missing = [s for s in SEEDS if s not in values]
    seeds = f"{n}" + (f" (missing {', '.join(map(str, missing))})" if missing and n else "")
    paper_text = f"{paper:.1f}" if paper is not None else "-"
    return f"{ours} | {seeds} | {paper_text} | {_statement(mean, std, n, paper)}"


def _strategy(shape: str) -> str:
    return "scratch" if shape == "square" else "direct"


def _main_rows(rows: Rows) -> list[str]:
    out = []
    for (method, horizon), paper in PAPER.items():
        spec = METHODS[method]
        for shape, paper_value in zip(SHAPES, paper, strict=True):
            values = _cell_values(rows, method, horizon, spec.env_id(shape), _strategy(shape))
            out.append(f"| {horizon} | {spec.label} | {shape} | {_strategy(shape)} | {_fmt(values, paper_value)} |")
    return out


def _fine_tune_rows(rows: Rows) -> list[str]:
    out = []
    for (method, shape), paper_value in PAPER_FINE_TUNE.items():
        values = _cell_values(rows, method, TRANSFER_HORIZON, METHODS[method].env_id(shape), "fine_tune")
        out.append(f"| {METHODS[method].label} | {shape} | {_fmt(values, paper_value)} |")
    return out


def _short(values: dict[int, float], expected: int = len(SEEDS)) -> str:
    """``mean ± std`` with the number of seeds when it is not all of them; ``pending`` without any."""
    if not values:
        return "pending"
    mean, std = mean_std(list(values.values()))
    return f"{mean:.1f} ± {std:.1f}" + (f" ({len(values)} of {expected} seeds)" if len(values) != expected else "")


def _square(rows: Rows, method: str, horizon: int = TRANSFER_HORIZON) -> dict[int, float]:
    return _cell_values(rows, method, horizon, METHODS[method].env_id("square"), "scratch")


def _headline_rows(rows: Rows) -> list[str]:
    """One row per method family: its three shapes on the env's reward, then with shaping (H = 20)."""
    out = []
    for label, own, shaped in HEADLINE:
        cells = [_short(_cell_values(rows, method, TRANSFER_HORIZON, METHODS[method].env_id(shape), _strategy(shape)))
                 for method in (own, shaped) for shape in SHAPES]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return out


def _ordering(rows: Rows, information: str) -> str:
    """One sentence: the methods of one information setting ordered by square success, pending ones named."""
    column = 1 if information == "env_reward" else 2
    ranked, pending = [], []
    for family in HEADLINE:
        values = _square(rows, family[column])
        if values:
            ranked.append((mean_std(list(values.values()))[0], family[0], len(values)))
        else:
            pending.append(family[0])
    prefix = {"env_reward": "On the env's reward", "shaped": "With shaping"}[information]
    text = f"{prefix}, by success on the square: "
    if ranked:
        ranked.sort(key=lambda r: -r[0])
        text += " > ".join(f"{name} {mean:.1f}%" + (f" ({seeds_text(n)})" if n != len(SEEDS) else "")
                           for mean, name, n in ranked)
    else:
        text += "no cell has run yet"
    if pending:
        text += f"; pending: {', '.join(pending)}"
    return text + "."


def _shaping_effect(rows: Rows) -> str:
    """How much Continuous's shaping changes each family's square success (points), where both settings ran."""
    parts = []
    for label, own, shaped in HEADLINE:
        a, b = _square(rows, own), _square(rows, shaped)
        if a and b:
            diff = mean_std(list(b.values()))[0] - mean_std(list(a.values()))[0]
            parts.append(f"{label} {'+' if diff >= 0 else '-'}{abs(diff):.1f}")
        else:
            parts.append(f"{label} pending")
    return "Shaping minus the env's reward, square, points: " + ", ".join(parts) + "."


def _continued_rows(rows: Rows, curves: Rows) -> list[str]:
    """Each continued method's seeds: success at the table's budget and after the continuation, and the first curve
    point at or above 50% (in primitives of equal robot time)."""
    out = []
    for spec in METHODS.values():
        if spec.continues is None:
            continue
        for horizon in spec.horizons:
            for seed in method_seeds(spec):
                at_budget = _square(rows, spec.continues, horizon).get(seed)
                after = _square(rows, spec.name, horizon).get(seed)
                points = [r for r in curves if r["method"] == spec.name and r["horizon"] == str(horizon)
                          and r["seed"] == str(seed)]
                first = next((r for r in sorted(points, key=lambda r: int(r["train_primitives"]))
                              if float(r["success_rate"]) >= 0.5), None)
                reached = ("pending" if not points else
                           f"{float(first['primitive_equivalent']):,.0f}" if first else "not reached")
                out.append(f"| {spec.label} | {seed} | "
                           f"{'pending' if at_budget is None else f'{at_budget:.0f}'} | "
                           f"{'pending' if after is None else f'{after:.0f}'} | {reached} |")
    return out


def _schedule_rows(rows: Rows) -> list[str]:
    """TS-MP-DQN's three smoothing schedules side by side, at each horizon and shape (no paper number)."""
    names = ("tsmpdqn", "tsmpdqn_scaled", "tsmpdqn_file_schedule")
    out = []
    for horizon in (10, 20):
        for shape in SHAPES:
            cells = [_short(_cell_values(rows, name, horizon, METHODS[name].env_id(shape), _strategy(shape)))
                     if horizon in METHODS[name].horizons else "-" for name in names]
            out.append(f"| {horizon} | {shape} | {_strategy(shape)} | " + " | ".join(cells) + " |")
    for shape in SHAPES[1:]:
        cells = [_short(_cell_values(rows, name, TRANSFER_HORIZON, METHODS[name].env_id(shape), "fine_tune"))
                 if METHODS[name].fine_tune else "-" for name in names]
        out.append(f"| {TRANSFER_HORIZON} | {shape} | fine_tune | " + " | ".join(cells) + " |")
    return out


def _time_rows(curves: Rows) -> list[str]:
    out = []
    for spec in METHODS.values():
        points = curve_points(curves, spec.name)
        if not points:
            continue
        reached = []
        for threshold in (0.5, 0.8):
            hit = robot_time_to(points, threshold)
            reached.append(f"{hit['robot_time'] / 3600:.1f} h ({hit['x']:,.0f})" if hit else "not reached")
        out.append(f"| {spec.label} | {int(max(p['seeds'] for p in points))} | {reached[0]} | {reached[1]} | "
                   f"{points[-1]['robot_time'] / 3600:.1f} h ({points[-1]['x']:,.0f}) |")
    return out


def _continuous_text(settings: Settings, budget: int) -> str:
    try:
        step_s = velocity_step_duration()
        steps = settings.steps(METHODS["continuous"], budget)
        return (f"{steps:,} velocity steps of {step_s:g} s ({steps * step_s:,.0f} s of robot time, the time of "
                f"{budget:,} primitives at the measured mean of {settings.primitive_duration_s:g} s per primitive)")
    except Exception as error:  # the report must still be written when the env cannot be built
        return f"(could not read the velocity env: {error})"


def _observed_text(curves: Rows) -> str:
    """Robot time per primitive actually trained, per primitive method (the last curve point of each run)."""
    last: dict[tuple[str, str, str], tuple[float, int]] = {}
    for r in curves:
        if r["method"] in METHODS and METHODS[r["method"]].counts_primitives and int(r["train_primitives"]) > 0:
            last[store.curve_key(r)] = (float(r["robot_time"]), int(r["train_primitives"]))
    per_method = []
    for name in METHODS:
        runs = [v for k, v in last.items() if k[0] == name]
        if runs:
            mean_s = sum(t for t, _ in runs) / sum(p for _, p in runs)
            per_method.append(f"{METHODS[name].label} {mean_s:.2f} s ({len(runs)} runs)")
    if not per_method:
        return ""
    return " In the primitive methods' own training runs a primitive took on average " + ", ".join(per_method) + \
        " of robot time."


def _shipped_schedule() -> tuple[str, float] | None:
    """tsmpdqn.yml's square entry's sigma decay: ("episodes", n) or ("fraction", f) (None if unreadable)."""
    try:
        import yaml

        import sb3_hybrid.zoo

        entries = yaml.safe_load((sb3_hybrid.zoo.hyperparams_dir() / "tsmpdqn.yml").read_text())
        entry = entries[METHODS["tsmpdqn"].env_id("square")]
        if entry.get("policy_noise_decay_episodes") is not None:
            return "episodes", float(entry["policy_noise_decay_episodes"])
        return "fraction", float(entry.get("policy_noise_decay_fraction", 1.0))  # TSMPDQN's default
    except Exception:
        return None


def _sigma_text(budget: int) -> str:
    shipped = _shipped_schedule()
    if shipped is None:
        return "decays as the file says"
    form, value = shipped
    if form == "episodes":
        return (f"decays to 0 over {value:,.0f} episodes, of which this budget gives about {budget // 20:,} at H = 20 "
                f"(more when successes end episodes early), so sigma ends near "
                f"{0.2 * (1 - min(1.0, budget / 20 / value)):.2f}")
    return (f"decays to 0 over {value:g} x budget / H episodes (`policy_noise_decay_fraction`): {value * budget / 20:,.0f} "
            f"at H = 20 and {value * budget / 10:,.0f} at H = 10 for this budget, so it reaches 0 within the run")


def render(settings: Settings, rows: Rows, curves: Rows) -> str:
    """The page's text for these table and curve rows."""
    budgets = sorted({int(r["train_primitives"]) for r in rows if r["strategy"] == "scratch"
                      and r["method"] in METHODS and METHODS[r["method"]].counts_primitives})
    budget = budgets[0] if len(budgets) == 1 else settings.budget
    trial_counts = sorted({int(r["trials"]) for r in rows})
    trials = trial_counts[0] if len(trial_counts) == 1 else settings.trials
    notes = []
    if len(budgets) > 1:
        notes.append(f"Note: the CSV mixes training budgets ({', '.join(map(str, budgets))} primitives).")
    if len(trial_counts) > 1:
        notes.append(f"Note: the CSV mixes trial counts ({', '.join(map(str, trial_counts))}).")
    _, why = zoo.load_fine_tune()
    text = string.Template(TEMPLATE.read_text()).substitute(
        budget=f"{budget:,}", continuous=_continuous_text(settings, budget), observed=_observed_text(curves),
        ft_actor_steps=f"{settings.ft_actor_steps:,}", ft_critic_steps=f"{settings.ft_critic_steps:,}",
        trials=trials, eval_seeds=f"{EVAL_SEED_BASE}-{EVAL_SEED_BASE + trials - 1}",
        training_seeds=f"{SEEDS[0]}-{SEEDS[-1]}",
        curve_seeds=f"{CURVE_SEED_BASE}-{CURVE_SEED_BASE + settings.curve_episodes - 1}", sigma=_sigma_text(budget),
        main_rows="\n".join(_main_rows(rows)), fine_tune_rows="\n".join(_fine_tune_rows(rows)),
        pending=f"\n\nPending: {why}." if why else "", schedule_rows="\n".join(_schedule_rows(rows)),
        headline_rows="\n".join(_headline_rows(rows)), env_order=_ordering(rows, "env_reward"),
        shaped_order=_ordering(rows, "shaped"), shaping_effect=_shaping_effect(rows),
        continued_rows="\n".join(_continued_rows(rows, curves)),
        time_rows="\n".join(_time_rows(curves)), notes="".join(f"\n{note}\n" for note in notes))
    return text.rstrip("\n") + "\n"  # one final newline, notes or none


def write_report(settings: Settings) -> Path:
    """Rewrite paper_table.md and learning_curves.png in the results directory from its CSVs."""
    rows = store.read_csv(settings.table_csv)
    curves = store.read_csv(settings.curves_csv)
    settings.results_dir.mkdir(parents=True, exist_ok=True)
    path = settings.results_dir / "paper_table.md"
    store.atomic_write_bytes(path, render(settings, rows, curves).encode())
    figure.write_figure(settings, curves)
    return path
