"""Reproduce the paper's simulation table and learning curves from one resumable command.

    python benchmarks/paper_table.py --dry-run            # the plan, what is done, the estimated time
    python benchmarks/paper_table.py --jobs 2             # train and evaluate every cell not yet done
    python benchmarks/paper_table.py --only method=tsmpdqn,horizon=20 --jobs 2
    python benchmarks/paper_table.py --report             # rewrite results/paper_table.md and the figure
    python benchmarks/paper_table.py --calibrate          # remeasure the plan's time constants
    python benchmarks/paper_table.py --reevaluate --only 'mpdqn_H20_seed0'   # rerun a committed model's trials

``python -m benchmarks.experiments`` (from the repository root) takes the same flags.

Cells. A *training cell* ``{method}_H{horizon}_seed{seed}`` trains one model on the square from scratch,
saves ``results/models/{cell}.zip`` and evaluates it with the deterministic policy on 100 seeded trials
of the square (strategy ``scratch``), the triangle and the pentagon (``direct``: the square policy
unchanged). A *fine-tune cell* ``{method}_H20_seed{seed}_ft_{shape}`` takes that H = 20 square model of
``tsmpdqn`` or ``mpdqn``, runs ``sb3_hybrid.fine_tune`` on the triangle or the pentagon (the paper's second
transfer strategy: the actor retrained against frozen Q-networks, then both fine-tuned), saves the model
and evaluates it on 100 trials of that shape (``fine_tune``).

Methods (every one reads its RL Zoo file from ``hyperparams/`` at run time, through RL Zoo's own
preprocessing, so a retuned file is picked up as it is): ``tsmpdqn``, ``mpdqn`` (``PegSquare-v0``),
``discrete`` (SB3 DQN, ``PegSquareDiscrete-v0``), ``continuous`` (SB3 SAC, ``PegSquareVelocity-v0``, at
H = 20 only, as in the paper), and the extra methods, only run when ``--only`` names them:
``tsmpdqn_file_schedule`` (TS-MP-DQN with sigma decayed over 10,000 episodes at any budget, the file's former
schedule), ``tsmpdqn_scaled`` (over ``budget // horizon`` episodes set absolutely), ``tsmpdqn_shaped``,
``mpdqn_shaped`` and ``discrete_shaped`` (with the reward settings sac.yml gives Continuous),
``continuous_unshaped`` (SAC on the env's own reward) and ``continuous_unshaped_4x`` (seeds 0 and 1 of it
continued to 4x the budget).

``--only`` takes one or more terms (repeat the flag or separate terms by spaces); a cell runs if any term
matches it. A term is either ``key=value[,key=value...]`` (all must match; values are globs) with keys
``method``, ``horizon``, ``seed``, ``strategy`` (``scratch`` or ``fine_tune``) and ``target`` (the
fine-tune shape; ``square`` for training cells), or a glob over cell names (``'tsmpdqn_H20_*'``). Extra
methods are selected only by a term that names them literally
(``method=tsmpdqn_scaled`` or ``'tsmpdqn_scaled_*'``), so ``--only horizon=20`` means the paper's table.

Resumability: a cell is done when its rows are in ``results/paper_table.csv``; a rerun skips it. Models
and CSVs are written to a temporary name and renamed, so an interrupted run leaves no partial row and no
corrupt model; a cell interrupted half way is simply trained again. See docs/guide/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import calibrate, evaluate, plan, report, schedule, zoo
from .cells import DEFAULT_RESULTS, Settings, select_cells


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="See docs/guide/benchmarks.md for the protocol, budgets and resuming.")
    parser.add_argument("--budget", type=_positive, default=30_000,
                        help="training primitives per run (default 30000); continuous gets the same robot time")
    parser.add_argument("--trials", type=_positive, default=100, help="evaluation trials per shape (default 100)")
    parser.add_argument("--curve-interval", type=_positive, default=2_500,
                        help="primitives between learning-curve evaluations (default 2500)")
    parser.add_argument("--curve-episodes", type=_positive, default=20, help="episodes per learning-curve point (default 20)")
    parser.add_argument("--ft-actor-steps", type=_non_negative, default=2_500,
                        help="fine-tune phase 1: primitives of actor-only training against frozen Q (default 2500)")
    parser.add_argument("--ft-critic-steps", type=_non_negative, default=7_500,
                        help="fine-tune phase 2: primitives of actor and critic training (default 7500)")
    parser.add_argument("--jobs", type=_positive, default=2, help="cells run at once, one process and one torch thread each")
    parser.add_argument("--only", action="append", nargs="+", default=[], metavar="TERM",
                        help="select cells: key=value[,key=value] (method, horizon, seed, strategy, target; glob values) "
                             "or a glob over cell names; several terms: any may match")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS, help="default: results/ of the repository")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--dry-run", action="store_true", help="print the plan and its estimated time; train nothing")
    mode.add_argument("--report", action="store_true", help="only rewrite paper_table.md and learning_curves.png")
    mode.add_argument("--calibrate", action="store_true", help="measure the time constants (one thread) and print them")
    mode.add_argument("--reevaluate", action="store_true",
                      help="rerun the trials of the selected cells' committed models and compare with their CSV rows")
    parser.add_argument("--calibrate-steps", type=_positive, default=2_000, help="timed training steps per method")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    settings = Settings(results_dir=args.results_dir.resolve(), budget=args.budget, trials=args.trials,
                        curve_interval=args.curve_interval, curve_episodes=args.curve_episodes,
                        ft_actor_steps=args.ft_actor_steps, ft_critic_steps=args.ft_critic_steps)
    if args.ft_actor_steps + args.ft_critic_steps == 0:
        parser.error("--ft-actor-steps and --ft-critic-steps are both 0: fine-tuning would train nothing")
    if args.calibrate:
        calibrate.calibrate(settings, args.calibrate_steps)
        return 0
    if args.report:
        print(f"wrote {report.write_report(settings)}")
        return 0
    only = [term for group in args.only for term in group]
    try:
        cells = select_cells(only)
    except ValueError as error:
        parser.error(str(error))
    if args.dry_run:
        plan.print_plan(cells, settings, args.jobs)
        return 0
    if args.reevaluate:
        checked = evaluate.reevaluate(cells, settings)
        for r in checked:
            print(f"{r['cell']:32s} {r['eval_env']:24s} {r['strategy']:9s} csv {r['csv']:.0%} now {r['now']:.0%} "
                  f"({r['trials']} trials){'' if r['agrees'] else '  DIFFERS beyond sampling error'}")
        if not checked:
            print("no selected cell has both a model and CSV rows")
        return 0 if all(r["agrees"] for r in checked) else 1
    zoo.set_one_thread()
    failed = schedule.run_plan(cells, settings, args.jobs)
    print(f"wrote {report.write_report(settings)}")
    if failed:
        print(f"{failed} cell(s) failed; their logs are in {settings.logs_dir}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
