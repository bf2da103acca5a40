"""Equal tuning effort for every method of the paper's table: the same RL Zoo ``-optimize`` search for each.

Every method gets the same number of Optuna trials (``--n-trials``), the same sampler and pruner, the same
number of intermediate evaluations and evaluation episodes per trial, and the same per-trial budget of
**simulated robot time**: ``--primitives`` primitives for the methods that act in primitives (TS-MP-DQN,
MP-DQN, the discrete baseline) and, for the velocity baseline, the velocity steps that take the same robot
time, converted exactly as the paper table (``benchmarks.experiments``) converts the table's budget (a primitive counts as
its measured mean duration, ``PRIMITIVE_DURATION_S`` = 2.55 s, i.e. 8.5 steps of 0.3 s), so that a search's
trial and a table cell of the same ``--primitives`` give SAC the same steps. Trials train on seed ``--seed``
(100 and up; seeds 0-4 are the paper-table evaluation seeds, never used to tune). One command runs at a time
(``--n-jobs 1``, one torch thread), as a 2-core machine allows.

A search is resumable: each method's study is an Optuna journal, ``<log-folder>/<study-prefix>-<method>.log``,
and RL Zoo runs trials until the study holds ``--n-trials`` (``--max-total-trials``), so rerunning the same
command after an interruption runs only the trials still missing (the killed run's unfinished trial is marked
failed and run again). A resumed search seeds RL Zoo (its sampler and its process) with ``--seed`` plus the
trials already run, so that the sampler draws new settings instead of the first ones again; RL Zoo does not seed
the trials themselves (``seed=None``), so no trial had a seed of its own to keep.

    python benchmarks/tuning_protocol.py --dry-run            # print the four commands
    python benchmarks/tuning_protocol.py --methods discrete    # run one method's search
    python benchmarks/tuning_protocol.py --n-trials 2 --primitives 2000 --methods tsmpdqn   # one cheap pilot
    python benchmarks/tuning_protocol.py --shipped            # each shipped file through the same trial
    python benchmarks/tuning_protocol.py --report results/baselines/tuning_search.md

(``python -m benchmarks.tuning_protocol`` from the repository root is the same command.)

Each search writes its trials under ``<log-folder>/<algo>/report_<env>_*.csv``. ``--shipped`` trains each
method's file as it ships under the protocol of one trial (same budget, evaluations, episodes and seed, no
search), so that a search's best value has a reference in the same units: the objective is RL Zoo's, the mean
evaluation return of the trial's last evaluation, in each method's own reward (SAC's is shaped and scaled by
its file), so values compare within a method, not across methods. ``--report`` tables both. Copy a better
trial into ``hyperparams/<algo>.yml`` by hand, with the search's id beside the change, and only after it has
beaten the shipped file at the table's budget on a tuning seed: a search below that budget ranks how fast a
setting learns, not where it ends.
"""

from __future__ import annotations

import argparse
import csv
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

if not __package__:
    # Run as a file, Python puts benchmarks/ first on the path; the package lives one level up, as under
    # `python -m benchmarks.tuning_protocol` from the repository root.
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from benchmarks.experiments.cells import METHODS as TABLE_METHODS
from benchmarks.experiments.cells import Settings

#: method of the table -> (RL Zoo algorithm, env id)
METHODS: dict[str, tuple[str, str]] = {
    "tsmpdqn": ("tsmpdqn", "PegSquare-v0"),
    "mpdqn": ("mpdqn", "PegSquare-v0"),
    "discrete": ("dqn", "PegSquareDiscrete-v0"),
    "continuous": ("sac", "PegSquareVelocity-v0"),
}
#: paper-table evaluation seeds, never used in a search
EVALUATION_SEEDS = range(5)


def velocity_steps(primitives: int) -> int:
    """Velocity-control steps with the robot time of ``primitives`` primitives: the paper table's conversion."""
    return Settings(results_dir=Path("."), budget=primitives, trials=0, curve_interval=primitives, curve_episodes=0,
                    ft_actor_steps=0, ft_critic_steps=0).steps(TABLE_METHODS["continuous"], primitives)


def _budgets(args: argparse.Namespace) -> list[tuple[str, str, int]]:
    """(algorithm, env id, per-trial budget in that env's steps) of each selected method; refuses evaluation seeds."""
    if args.seed in EVALUATION_SEEDS:
        raise SystemExit(f"--seed {args.seed} is a paper-table evaluation seed; tune on seeds >= 100")
    return [(*METHODS[method], velocity_steps(args.primitives) if method == "continuous" else args.primitives)
            for method in args.methods]


#: where ``--shipped`` runs go, under the log folder
SHIPPED_FOLDER = "shipped"


def _study_name(study_prefix: str, method: str) -> str:
    return f"{study_prefix}-{method}"


def _journal_path(log_folder: Path, study_prefix: str, method: str) -> Path:
    return log_folder / f"{_study_name(study_prefix, method)}.log"


def journal(args: argparse.Namespace, method: str) -> Path:
    """The Optuna journal of ``method``'s search: where its trials are kept between sittings."""
    return _journal_path(Path(args.log_folder), args.study_prefix, method)


def _load_study(log_folder: Path, study_prefix: str, method: str) -> optuna.Study | None:
    path = _journal_path(log_folder, study_prefix, method)
    if not path.is_file():
        return None
    storage = JournalStorage(JournalFileBackend(str(path)))
    return optuna.load_study(study_name=_study_name(study_prefix, method), storage=storage)


def trials_run(args: argparse.Namespace, method: str, *, fail_unfinished: bool = False) -> int:
    """Finished (complete or pruned) trials of ``method``'s study; ``fail_unfinished`` first marks the trials a
    killed run left running as failed (one search runs at a time, so no other worker owns them)."""
    study = _load_study(Path(args.log_folder), args.study_prefix, method)
    if study is None:
        return 0
    if fail_unfinished:
        for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def commands(args: argparse.Namespace, done: dict[str, int] | None = None) -> list[list[str]]:
    """The RL Zoo command of each selected method, identical but for algorithm, env and budget unit.

    :param done: trials each method's study already holds (a resumed search); a method with all its trials is left out
    """
    out = []
    for method, (algo, env_id, budget) in zip(args.methods, _budgets(args), strict=True):
        already = (done or {}).get(method, 0)
        if already >= args.n_trials:
            continue
        out.append([
            sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "-n", str(budget), "-optimize",
            "--n-trials", str(args.n_trials), "--max-total-trials", str(args.n_trials), "--n-jobs", "1",
            "--sampler", args.sampler, "--pruner", args.pruner,
            "--n-startup-trials", str(args.n_startup_trials), "--n-evaluations", str(args.n_evaluations),
            "--eval-episodes", str(args.eval_episodes), "--seed", str(args.seed + already), "--num-threads", "1",
            "-f", args.log_folder, "--storage", str(journal(args, method)),
            "--study-name", _study_name(args.study_prefix, method), "--no-optim-plots",
        ])
    return out


def shipped_commands(args: argparse.Namespace) -> list[list[str]]:
    """Each selected method's shipped file trained as one trial of the search would be, without the search."""
    out = []
    for algo, env_id, budget in _budgets(args):
        out.append([
            sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "-n", str(budget),
            # RL Zoo's trials evaluate every n_timesteps // n_evaluations steps, the last at the end
            "--eval-freq", str(budget // args.n_evaluations), "--eval-episodes", str(args.eval_episodes),
            "--seed", str(args.seed), "--num-threads", "1", "-f", str(Path(args.log_folder) / SHIPPED_FOLDER),
        ])
    return out


def _latest(paths: list[Path]) -> Path | None:
    return max(paths, key=lambda path: path.stat().st_mtime) if paths else None


def _search_trials(log_folder: Path, study_prefix: str, method: str) -> list[dict[str, Any]]:
    """The trials of ``method``'s search as (number, state, value, seconds, params) dicts: from its journal, or
    else from the newest report RL Zoo wrote at the end of a search run without one (in memory)."""
    study = _load_study(log_folder, study_prefix, method)
    if study is not None:
        return [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
                 "seconds": t.duration.total_seconds() if t.duration else 0.0} for t in study.get_trials(deepcopy=False)]
    algo, env_id = METHODS[method]
    found = _latest(list((log_folder / algo).glob(f"report_{env_id}_*.csv")))
    rows = list(csv.DictReader(found.open())) if found else []
    return [{"number": int(r["number"]), "state": r["state"], "value": float(r["value"]) if r["value"] else None,
             "params": {k.removeprefix("params_"): v for k, v in r.items() if k.startswith("params_")},
             "seconds": _seconds(r["duration"]) if r["duration"] else 0.0} for r in rows]


def report(log_folder: Path, methods: list[str], study_prefix: str = "peg-table") -> str:
    """A markdown table of each method's search (trials, best value and its parameters) and its shipped file's value."""
    lines = ["| method | trials complete / pruned | search time | best value (trial) | shipped file's value | "
             "best trial's parameters |", "|---|---|---|---|---|---|"]
    for method in methods:
        algo, env_id = METHODS[method]
        trials = _search_trials(log_folder, study_prefix, method)
        complete = [t for t in trials if t["state"] == "COMPLETE"]
        pruned = sum(t["state"] == "PRUNED" for t in trials)
        seconds = sum(t["seconds"] for t in trials)
        best = max(complete, key=lambda t: t["value"]) if complete else None
        shipped = _latest(list((log_folder / SHIPPED_FOLDER / algo).glob(f"{env_id}_*/evaluations.npz")))
        shipped_value = _shipped_value(shipped) if shipped else "not run"
        params = ", ".join(f"{k}={_short(v)}" for k, v in best["params"].items()) if best else ""
        best_text = f"{best['value']:.4g} ({best['number']})" if best else "none"
        lines.append(f"| {method} ({algo}) | {len(complete)} / {pruned} | {seconds / 60:.1f} min | {best_text} | "
                     f"{shipped_value} | {params} |")
    return "\n".join(lines) + "\n"


def _shipped_value(evaluations: Path) -> str:
    """The last evaluation's mean return of a shipped run and, where the env reports it, its success rate."""
    data = np.load(evaluations)
    text = f"{data['results'][-1].mean():.4g}"
    if "successes" in data and len(data["successes"]):
        text += f" ({data['successes'][-1].mean():.0%} success)"
    return text


def _seconds(duration: str) -> float:
    """Seconds of a pandas timedelta as Optuna's report writes it: ``0 days 00:01:02.5``."""
    days, clock = duration.split(" days ")
    hours, minutes, seconds = clock.split(":")
    return ((int(days) * 24 + int(hours)) * 60 + int(minutes)) * 60 + float(seconds)


def _short(value: Any) -> str:
    try:
        return f"{float(value):.3g}"
    except (TypeError, ValueError):
        return str(value)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(METHODS))
    parser.add_argument("--n-trials", type=int, default=20, help="Optuna trials per method")
    parser.add_argument("--primitives", type=int, default=30_000, help="per-trial budget in primitives")
    parser.add_argument("--n-evaluations", type=int, default=6, help="intermediate evaluations per trial (pruning)")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--n-startup-trials", type=int, default=5, help="random trials before TPE")
    parser.add_argument("--sampler", default="tpe", choices=["random", "tpe"])
    parser.add_argument("--pruner", default="median", choices=["halving", "median", "none"])
    parser.add_argument("--seed", type=int, default=100, help="training seed of every trial (>= 100)")
    parser.add_argument("--log-folder", default="logs/tuning")
    parser.add_argument("--study-prefix", default="peg-table")
    parser.add_argument("--shipped", action="store_true", help="train each shipped file as one trial, no search")
    parser.add_argument("--report", type=Path, metavar="FILE", help="write the table of searches; run nothing")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    return parser


def main() -> None:
    args = build_parser().parse_args()
    if args.report is not None:
        text = report(Path(args.log_folder), args.methods, args.study_prefix)
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(text)
        print(text, end="")
        return
    if args.shipped:
        todo = shipped_commands(args)
    else:
        done = {m: trials_run(args, m, fail_unfinished=not args.dry_run) for m in args.methods}
        for method, count in done.items():
            if count:
                print(f"# {method}: {count} of {args.n_trials} trials already in {journal(args, method)}", flush=True)
        todo = commands(args, done)
    for cmd in todo:
        print(shlex.join(cmd), flush=True)
        if args.dry_run:
            continue
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        print(f"# {cmd[cmd.index('--algo') + 1]}: {time.perf_counter() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
