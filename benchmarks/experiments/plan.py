"""The plan: what each selected cell's status is, what it costs, and the printed plan of ``--dry-run``."""

from __future__ import annotations

import fcntl
from collections.abc import Sequence

from . import store, zoo
from .cells import (
    CURVE_SEED_BASE,
    EVAL_SEED_BASE,
    METHODS,
    SEEDS,
    SHAPES,
    Cell,
    Settings,
    velocity_env_facts,
    velocity_step_duration,
)

# Time constants of the estimate, from `python -m benchmarks.experiments --calibrate` (calibrate.py, one torch
# thread): TRAIN is seconds of wall time per 1000 training env steps (primitives; 0.3 s velocity steps for
# `continuous`) after learning starts, at H = 20; EVAL is seconds per 1000 env steps under random actions. They
# only size the plan: machine load moves them by about +-50 %, and two runs on two cores are assumed not to slow
# each other. Remeasure after anything that changes the physics or the algorithms' speed.
TRAIN_S_PER_1000 = {"tsmpdqn": 11.0, "mpdqn": 11.2, "discrete": 17.2, "continuous": 18.4}
EVAL_S_PER_1000 = {"tsmpdqn": 5.8, "mpdqn": 6.7, "discrete": 13.8, "continuous": 2.3}


def cell_status(cell: Cell, settings: Settings, done_keys: set[tuple[str, ...]], planned: set[str],
                fine_tune_why: str) -> str:
    if cell.finished(done_keys):
        return "done"
    running = settings.logs_dir / f"{cell.name}.running"
    if running.exists():
        with open(running) as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return "running"
    if cell.strategy == "fine_tune" and fine_tune_why:
        return "pending"
    if cell.source is not None and not (settings.models_dir / f"{cell.source}.zip").is_file() \
            and cell.source not in planned:
        return "needs-source"
    return "todo"


def _episode_steps(cell: Cell, settings: Settings) -> int:
    """Longest episode in env steps (an upper bound for the cost of an evaluation episode)."""
    if cell.spec.counts_primitives:
        return cell.horizon
    return velocity_env_facts(cell.horizon)[1]


def estimate_seconds(cell: Cell, settings: Settings) -> float:
    spec = cell.spec
    key = spec.timing_key
    episode = _episode_steps(cell, settings)
    if cell.strategy == "fine_tune":
        train = settings.ft_actor_steps + settings.ft_critic_steps
        return train / 1000 * TRAIN_S_PER_1000[key] + settings.trials * episode / 1000 * EVAL_S_PER_1000[key]
    # a continued run trains (and draws curve points) only beyond its source's budget
    steps = settings.steps(spec, settings.budget) * (spec.budget_factor - (1 if spec.continues else 0))
    n_curves = steps // settings.steps(spec, settings.curve_interval) + 1
    eval_steps = (n_curves * settings.curve_episodes + len(SHAPES) * settings.trials) * episode
    return steps / 1000 * TRAIN_S_PER_1000[key] + eval_steps / 1000 * EVAL_S_PER_1000[key]


def schedule_hours(durations: Sequence[float], jobs: int) -> float:
    """Wall hours of running the durations on `jobs` workers, longest first (fine-tune cells wait for their
    source, which this ignores: they are short and come last)."""
    workers = [0.0] * jobs
    for d in sorted(durations, reverse=True):
        i = workers.index(min(workers))
        workers[i] += d
    return max(workers) / 3600


def print_plan(cells: Sequence[Cell], settings: Settings, jobs: int) -> dict[str, str]:
    _, why = zoo.load_fine_tune()
    done_keys = store.finished_keys(settings)
    planned = {c.name for c in cells}
    statuses = {c.name: cell_status(c, settings, done_keys, planned, why) for c in cells}
    cont = METHODS["continuous"]
    print(f"budget: {settings.budget} primitives per training run (tsmpdqn, mpdqn, discrete); continuous: "
          f"{settings.steps(cont, settings.budget)} velocity steps of {velocity_step_duration():g} s = the robot time "
          f"of {settings.budget} primitives at {settings.primitive_duration_s:g} s each")
    print(f"learning curves: every {settings.curve_interval} primitives ({settings.steps(cont, settings.curve_interval)} "
          f"velocity steps), {settings.curve_episodes} episodes, seeds {CURVE_SEED_BASE}-"
          f"{CURVE_SEED_BASE + settings.curve_episodes - 1}; final evaluation {settings.trials} trials per shape, seeds "
          f"{EVAL_SEED_BASE}-{EVAL_SEED_BASE + settings.trials - 1}; training seeds {SEEDS[0]}-{SEEDS[-1]}")
    print(f"fine-tune: {settings.ft_actor_steps} primitives actor only, then {settings.ft_critic_steps} actor and "
          f"critics" + (f"; PENDING: {why}" if why else ""))
    print(f"results: {settings.results_dir}")
    print(f"{'cell':<40} {'status':<13} {'estimate':>9}")
    todo_seconds = []
    for cell in cells:
        status = statuses[cell.name]
        seconds = estimate_seconds(cell, settings)
        if status == "todo":
            todo_seconds.append(seconds)
        print(f"{cell.name:<40} {status:<13} {seconds / 60:>7.1f} m")
    counts = {s: sum(1 for v in statuses.values() if v == s) for s in sorted(set(statuses.values()))}
    print("cells: " + ", ".join(f"{n} {s}" for s, n in counts.items()) + f" (of {len(cells)})")
    print(f"estimated time of the {len(todo_seconds)} cells to run: {sum(todo_seconds) / 3600:.1f} h of one core, "
          f"about {schedule_hours(todo_seconds, jobs):.1f} h at --jobs {jobs} (evaluations counted at full episode "
          f"length, an upper bound; constants measured with --calibrate)")
    stale = {r["train_primitives"] for r in store.read_csv(settings.table_csv)
             if r["strategy"] != "fine_tune" and METHODS.get(r["method"], cont).counts_primitives
             and r["train_primitives"] != str(settings.budget)}
    if stale:
        print(f"WARNING: {settings.table_csv} holds runs of other budgets ({', '.join(sorted(stale))} primitives); "
              f"they count as done. Use another --results-dir for another budget.")
    return statuses

