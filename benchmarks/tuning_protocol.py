"""Equal tuning effort for every method of the paper's table: the same RL Zoo ``-optimize`` search for each.

Every method gets the same number of Optuna trials (``--n-trials``), the same sampler and pruner, the same
number of intermediate evaluations and evaluation episodes per trial, and the same per-trial budget of
**simulated robot time**: ``--primitives`` primitives for the methods that act in primitives (TS-MP-DQN,
MP-DQN, the discrete baseline) and, for the velocity baseline, the velocity steps that take the same robot
time, converted exactly as ``benchmarks/paper_table.py`` converts the table's budget (a primitive counts as
its measured mean duration, ``PRIMITIVE_DURATION_S`` = 2.55 s, i.e. 8.5 steps of 0.3 s), so that a search's
trial and a table cell of the same ``--primitives`` give SAC the same steps. Trials train on seed ``--seed``
(100 and up; seeds 0-4 are the paper-table evaluation seeds, never used to tune). One command runs at a time
(``--n-jobs 1``, one torch thread), as a 2-core machine allows.

    python benchmarks/tuning_protocol.py --dry-run            # print the four commands
    python benchmarks/tuning_protocol.py --methods discrete    # run one method's search
    python benchmarks/tuning_protocol.py --n-trials 2 --primitives 2000 --methods tsmpdqn   # one cheap pilot

Each search writes its best hyperparameters under ``<log-folder>/<algo>/report_<env>_*``; copy them into
``hyperparams/<algo>.yml`` by hand, with the search's id beside the change.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_table as table  # a sibling script, not a package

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
    return table.Settings(results_dir=Path("."), budget=primitives, trials=0, curve_interval=primitives, curve_episodes=0,
                          ft_actor_steps=0, ft_critic_steps=0).steps(table.METHODS["continuous"], primitives)


def commands(args: argparse.Namespace) -> list[list[str]]:
    """The RL Zoo command of each selected method, identical but for algorithm, env and budget unit."""
    if args.seed in EVALUATION_SEEDS:
        raise SystemExit(f"--seed {args.seed} is a paper-table evaluation seed; tune on seeds >= 100")
    out = []
    for method in args.methods:
        algo, env_id = METHODS[method]
        budget = velocity_steps(args.primitives) if method == "continuous" else args.primitives
        out.append([
            sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "-n", str(budget), "-optimize",
            "--n-trials", str(args.n_trials), "--n-jobs", "1", "--sampler", args.sampler, "--pruner", args.pruner,
            "--n-startup-trials", str(args.n_startup_trials), "--n-evaluations", str(args.n_evaluations),
            "--eval-episodes", str(args.eval_episodes), "--seed", str(args.seed), "--num-threads", "1",
            "-f", args.log_folder, "--study-name", f"{args.study_prefix}-{method}", "--no-optim-plots",
        ])
    return out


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
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    return parser


def main() -> None:
    args = build_parser().parse_args()
    for cmd in commands(args):
        print(shlex.join(cmd), flush=True)
        if args.dry_run:
            continue
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        print(f"# {cmd[cmd.index('--algo') + 1]}: {time.perf_counter() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
