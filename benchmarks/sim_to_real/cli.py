"""The command: plan the cells, skip those in the CSV, run the rest (``--jobs`` processes), append each row as it
finishes, then rewrite the page and the figure."""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import fcntl
import multiprocessing
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from benchmarks.experiments import store

from . import report
from .plan import (
    CSV_COLUMNS,
    FORCE_LIMIT_N,
    ROW_KEY,
    TABLE_GAP,
    TASKS,
    TRIAL_S,
    TRIALS,
    Cell,
    all_cells,
    default_results,
    parse_gap,
    select,
)


def _list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sim_to_real", description=__doc__,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--results", type=Path, default=default_results(),
                        help="results folder: models/ is read, sim_to_real.csv / .md / .png are written")
    parser.add_argument("--models", type=Path, default=None,
                        help="the models' folder instead of RESULTS/models (another run's models, evaluated into RESULTS)")
    parser.add_argument("--tasks", "--only", type=_list, default=None, metavar="T1,T2",
                        help=f"tasks to run (globs): {', '.join(TASKS)}; default all")
    parser.add_argument("--methods", type=_list, default=None, metavar="M1,M2", help="methods (globs); default all")
    parser.add_argument("--seeds", type=_list, default=None, metavar="S1,S2", help="training seeds (globs); default 0-4")
    parser.add_argument("--gaps", type=_list, default=[TABLE_GAP], metavar="G1,G2",
                        help="gaps of the table's cells: none, default, hard, or PRESET@SEVERITY (default@0.5)")
    parser.add_argument("--no-curve", action="store_true", help="leave out the robustness curve's cells (the square "
                        "at severities 0, 0.5, 1.5, 2 of the default gap)")
    parser.add_argument("--trials", type=int, default=TRIALS, help="trials per cell")
    parser.add_argument("--force-limit", type=float, default=FORCE_LIMIT_N,
                        help="the safety layer's force limit (N); a trial above it fails")
    parser.add_argument("--jobs", type=int, default=1, help="cells run at once, one process each (plus its server)")
    parser.add_argument("--dry-run", action="store_true", help="print the plan and an estimate of its wall time")
    parser.add_argument("--report", action="store_true", help="only rewrite the .md and .png from the CSV")
    return parser


@contextlib.contextmanager
def csv_lock(results: Path) -> Iterator[None]:
    """One writer of the CSV at a time, across invocations."""
    (results / "logs").mkdir(parents=True, exist_ok=True)
    with open(results / "logs" / ".sim_to_real.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def row_key(row: dict[str, str]) -> tuple[str, ...]:
    return tuple(row[c] for c in ROW_KEY)


def estimate(cells: Sequence[Cell], rows: Sequence[dict[str, str]], trials: int) -> float:
    """Wall seconds for ``cells``: each method's measured seconds per trial where the CSV has its rows, else TRIAL_S."""
    measured: dict[str, list[float]] = {}
    for r in rows:
        measured.setdefault(r["method"], []).append(float(r["wall_s"]) / max(int(r["trials"]), 1))
    total = 0.0
    for cell in cells:
        per_trial = measured.get(cell.method)
        default = TRIAL_S["velocity" if cell.velocity else "primitive"]
        total += trials * (sum(per_trial) / len(per_trial) if per_trial else default)
    return total


def _outcomes(todo: Sequence[Cell], results: Path, args: argparse.Namespace) -> Iterator[tuple[Cell, dict | None, str]]:
    """Each cell's (cell, row or None, error) as it finishes: in this process for one job, else in ``--jobs`` fresh
    interpreters (spawned: no torch or socket state shared)."""
    from .run import worker

    jobs = (str(models_dir(args)), args.trials, args.force_limit)
    if args.jobs == 1:
        for cell in todo:
            yield worker(cell, *jobs)
        return
    with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for future in concurrent.futures.as_completed([pool.submit(worker, cell, *jobs) for cell in todo]):
            yield future.result()


def models_dir(args: argparse.Namespace) -> Path:
    return args.models if args.models is not None else args.results / "models"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    results: Path = args.results
    csv_path, md_path, png_path = (results / f"sim_to_real.{ext}" for ext in ("csv", "md", "png"))
    if args.report:
        report.write_report(csv_path, md_path, png_path)
        print(f"wrote {md_path} and {png_path}")
        return 0
    if args.trials < 1 or args.jobs < 1 or not args.force_limit > 0:
        parser.error("--trials and --jobs are at least 1, --force-limit above 0")
    try:
        for gap in args.gaps:
            parse_gap(gap)
        cells = select(all_cells(models_dir(args), curve=not args.no_curve, gaps=args.gaps), args.tasks, args.methods,
                       args.seeds)
    except ValueError as error:
        parser.error(str(error))
    rows = store.read_csv(csv_path)
    done = {row_key(r) for r in rows}
    todo = [c for c in cells if c.key not in done]
    left = estimate(todo, rows, args.trials) / max(args.jobs, 1)
    print(f"{len(cells)} cells selected, {len(cells) - len(todo)} in {csv_path.name}, {len(todo)} to run "
          f"({args.trials} trials each, {args.jobs} job(s)): about {left / 3600:.1f} h", flush=True)
    if args.dry_run:
        for cell in todo:
            print(f"  {cell.name}  (model {cell.model_name})")
        return 0
    results.mkdir(parents=True, exist_ok=True)
    errors: list[str] = []
    for cell, row, reason in _outcomes(todo, results, args):
        if row is None:
            errors.append(reason)
            print(f"FAILED {reason}", file=sys.stderr, flush=True)
            continue
        with csv_lock(results):
            store.replace_rows(csv_path, CSV_COLUMNS, [row], row_key)
            report.write_report(csv_path, md_path, png_path)  # the page follows the CSV, cell by cell
        print(f"{cell.name}: success {float(row['success_rate']):.3f}, peak force {row['max_force_n']} N, "
              f"{row['wall_s']} s", flush=True)
    report.write_report(csv_path, md_path, png_path)
    if errors:
        print(f"{len(errors)} cell(s) failed:\n  " + "\n  ".join(errors), file=sys.stderr)
        return 1
    return 0
