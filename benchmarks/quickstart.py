"""The README's quick start, run as it is written, on several seeds.

``python benchmarks/quickstart.py`` runs ``rl_zoo3 train --algo tsmpdqn --env PegSquare-v0 -n 30000
--num-threads 1 --seed S`` (the README's command less ``--progress``) for seeds 0-4, in a subprocess each, and
evaluates every saved model as the paper table evaluates a square cell: deterministic policy, 100 trials reset
with seeds 20000-20099, the env built through the file's RL Zoo pipeline. Rows go to
``results/quickstart.csv`` (one per seed; a seed whose row exists is skipped, so a killed run resumes), and
``results/quickstart.md`` is rewritten from them after each seed (``--report`` only rewrites it).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

if not __package__:
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from benchmarks.experiments import evaluate, store, zoo
from benchmarks.experiments.cells import EVAL_SEED_BASE, METHODS, Settings, seeds_text
from benchmarks.experiments.report import mean_std

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
COLUMNS = ("seed", "primitives", "trials", "success_rate", "mean_primitives", "train_wall_s")
ENV_ID = "PegSquare-v0"
HORIZON = 20  # the max_primitives of hyperparams/tsmpdqn.yml, which the command reads


def train_command(seed: int, primitives: int, log_folder: Path) -> list[str]:
    return [sys.executable, "-m", "rl_zoo3.train", "--algo", "tsmpdqn", "--env", ENV_ID, "-n", str(primitives),
            "--num-threads", "1", "--seed", str(seed), "-f", str(log_folder)]


def shown_command(primitives: int) -> str:
    return f"rl_zoo3 train --algo tsmpdqn --env {ENV_ID} -n {primitives} --num-threads 1 --seed S"


def settings(results_dir: Path, trials: int) -> Settings:
    # only the evaluation reads it: the budget and curve settings do not enter the trials
    return Settings(results_dir, budget=0, trials=trials, curve_interval=0, curve_episodes=0, ft_actor_steps=0,
                    ft_critic_steps=0)


def evaluate_model(model_path: Path, trials: int, results_dir: Path) -> tuple[float, float | None]:
    """Success rate and mean primitives of the successes, over the paper table's evaluation seeds."""
    setup = zoo.zoo_setup(METHODS["tsmpdqn"], HORIZON, settings(results_dir, trials))
    model = setup.algo_class.load(model_path, device="cpu")
    venv = zoo.committed_eval_venv(setup, model_path, ENV_ID)
    try:
        return evaluate.run_trials(model, venv, range(EVAL_SEED_BASE, EVAL_SEED_BASE + trials))
    finally:
        venv.close()


def run_seed(seed: int, primitives: int, trials: int, results_dir: Path) -> dict[str, str]:
    log_folder = results_dir / "logs" / "quickstart" / f"seed{seed}"
    model_path = log_folder / "tsmpdqn" / f"{ENV_ID}_1" / f"{ENV_ID}.zip"
    start = time.perf_counter()
    if not model_path.is_file():
        if log_folder.exists():  # a killed run's partial folder would make RL Zoo count up to _2
            shutil.rmtree(log_folder)
        log_folder.mkdir(parents=True)
        with open(log_folder / "train.log", "w") as log:
            subprocess.run(train_command(seed, primitives, log_folder), check=True, stdout=log, stderr=subprocess.STDOUT,
                           cwd=ROOT)
    wall = time.perf_counter() - start
    rate, mean_len = evaluate_model(model_path, trials, results_dir)
    return {"seed": str(seed), "primitives": str(primitives), "trials": str(trials), "success_rate": f"{rate:.4f}",
            "mean_primitives": "" if mean_len is None else f"{mean_len:.2f}", "train_wall_s": f"{wall:.1f}"}


def report(results_dir: Path) -> str:
    rows = sorted(store.read_csv(results_dir / "quickstart.csv"), key=lambda r: int(r["seed"]))
    lines = ["# The README's quick start, over seeds", "",
             "Written by `python benchmarks/quickstart.py` (or `--report`) from `quickstart.csv`.", ""]
    if not rows:
        lines.append("No seed has run yet.")
    else:
        mean, std = mean_std([100 * float(r["success_rate"]) for r in rows])
        primitives = sorted({r["primitives"] for r in rows})
        trials = sorted({r["trials"] for r in rows})
        text = (f"Each seed S ran `{shown_command(int(primitives[0]))}` with the shipped `hyperparams/tsmpdqn.yml` "
                f"and no other flag; its model was evaluated deterministically on {'/'.join(trials)} trials of "
                f"{ENV_ID} reset with seeds {EVAL_SEED_BASE}-{EVAL_SEED_BASE + int(trials[-1]) - 1}, none used in "
                "training.")
        lines += [textwrap.fill(text, 115, break_on_hyphens=False, break_long_words=False), "",
                  "| seed | success % | mean primitives of the successes |", "|---|---|---|"]
        lines += [f"| {r['seed']} | {100 * float(r['success_rate']):.1f} | {r['mean_primitives'] or '-'} |" for r in rows]
        lines += ["", f"Mean ± std over {seeds_text(len(rows))}: {mean:.1f} ± {std:.1f}%."]
    text = "\n".join(lines) + "\n"
    store.atomic_write_bytes(results_dir / "quickstart.md", text.encode())
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--primitives", type=int, default=30_000, help="the -n of the command (default: the README's)")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--results-dir", type=Path, default=RESULTS)
    parser.add_argument("--report", action="store_true", help="only rewrite quickstart.md from quickstart.csv")
    args = parser.parse_args(argv)
    if args.primitives < 1 or args.trials < 1:
        parser.error("--primitives and --trials must be at least 1")
    if not args.report:
        zoo.set_one_thread()  # the training subprocesses inherit it
        csv_path = args.results_dir / "quickstart.csv"
        for seed in args.seeds:
            if any(r["seed"] == str(seed) for r in store.read_csv(csv_path)):
                print(f"seed {seed}: row exists, skipped", flush=True)
                continue
            row = run_seed(seed, args.primitives, args.trials, args.results_dir)
            with store.results_lock(settings(args.results_dir, args.trials)):  # two commands may share the CSV
                store.replace_rows(csv_path, COLUMNS, [row], key=lambda r: (r["seed"],))
                report(args.results_dir)
            print(f"seed {seed}: {100 * float(row['success_rate']):.1f}% success", flush=True)
    print(report(args.results_dir), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
