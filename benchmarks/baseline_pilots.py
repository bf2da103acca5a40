"""Pilot runs of the table's baselines with changed hyperparameters, on tuning seeds only.

    python benchmarks/baseline_pilots.py --method discrete --variants shipped lr_1e-4 --seeds 100 101 --jobs 2
    python benchmarks/baseline_pilots.py --report          # the summary table of everything run so far
    python benchmarks/baseline_pilots.py --list            # the variants and what each one changes

(``python -m benchmarks.baseline_pilots`` from the repository root is the same command.)

Each run trains one method on the square with the table's budget and pipeline (``benchmarks.experiments``:
the shipped hyperparams file read through RL Zoo, the variant's entries replacing the file's as ``-params``
would, the same horizon and budget), logs the deterministic success on 20 seeded episodes every 2,500
primitives, and ends with 100 seeded trials. Seeds 0-4 train the table and are refused here, and the
evaluation episodes use their own seeds (PILOT_CURVE_SEED_BASE, PILOT_EVAL_SEED_BASE), disjoint from the
table's curve and trial seeds, so nothing chosen here is chosen on the table's evaluation.

Results go to ``results/baselines/pilot_curves.csv`` and ``results/baselines/pilots.csv`` (one row per run);
a run whose row exists is skipped, so the command resumes. ``--report`` (and every run) also draws
``results/baselines/pilot_curves.png``: one panel per method and horizon, one curve per variant (the mean over
its seeds, the band their range), so a variant's curve stands beside the shipped file's.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import io
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

if not __package__:
    # Run as a file, Python puts benchmarks/ first on the path; the package lives one level up, as under
    # `python -m benchmarks.baseline_pilots` from the repository root.
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from benchmarks.experiments import evaluate, store, train, zoo
from benchmarks.experiments.cells import METHODS, REPO, SEEDS, TRANSFER_HORIZON, Cell, Settings

RESULTS = REPO / "results" / "baselines"
#: printed under the figure, so that a reader of the image knows how to regenerate it
FIGURE_COMMAND = "python benchmarks/baseline_pilots.py --report"
PILOT_CURVE_SEED_BASE = 30_000
PILOT_EVAL_SEED_BASE = 40_000

# sac.yml's first entry (v1) differed from the shipped one in these keys only (RL Zoo replaces a key whole)
_SAC_V1: dict[str, Any] = {"env_kwargs": {"max_primitives": 20}, "env_wrapper": None}

# the reward wrappers of sac.yml's square entry: the goal reward 1e3 scaled to 1, then 1 per cm of progress
_SAC_WRAPPERS: list[dict[str, Any]] = [{"peg_envs.wrappers.ScaleReward": {"scale": 0.001}},
                                       {"peg_envs.wrappers.PotentialShaping": {"scale": 1.0, "gamma": 1.0}}]

# sac.yml's reward settings (what the *_shaped methods get), all three and one at a time: which of them is it that
# keeps the primitive methods from learning with them?
_SAC_REWARD_VARIANTS: dict[str, dict[str, Any]] = {
    "sac_reward": {"env_wrapper": _SAC_WRAPPERS, "env_kwargs": {"max_primitives": 20, "reward_to_go_discount": 0.95}},
    "sac_scale_only": {"env_wrapper": _SAC_WRAPPERS[:1]},
    "sac_shaping_only": {"env_wrapper": _SAC_WRAPPERS[1:]},
    "sac_discount_only": {"env_kwargs": {"max_primitives": 20, "reward_to_go_discount": 0.95}},
}

#: what each variant replaces in the method's shipped hyperparams entry (empty: the file as it ships)
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "discrete": {
        "shipped": {},
        # Adam's steps are the same size whatever the loss scale; a smaller rate slows the drift of Q that
        # the shipped run's collapse after reaching 100% suggests
        "lr_1e-4": {"learning_rate": 1e-4},
        # the goal reward 1e3 maps to 1: the Huber loss of SB3's DQN works on errors of order 1 again
        "scaled": {"env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
        # a target network held for 500 gradient steps instead of tracking the online one at tau 0.01
        "hard_target": {"tau": 1.0, "target_update_interval": 500},
        "scaled_lr_1e-4": {"learning_rate": 1e-4, "env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
        "scaled_hard_target": {"tau": 1.0, "target_update_interval": 500,
                               "env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
        "timeout_terminal": {"replay_buffer_kwargs": {"handle_timeout_termination": False}},
        # epsilon decays over 30% of the budget instead of 10%: at H = 10 the shipped runs mostly end truncated
        # while still moving (results/failure_modes.md), as if they had seen too few paths that reach the hole
        "explore_0.3": {"exploration_fraction": 0.3},
    },
    "tsmpdqn": {
        "shipped": {},
        # The env's reward to go on success (reward x (1 + steps left)) is what hovering at the goal until the
        # truncation would earn; SB3's buffers bootstrap through a truncation instead, which values hovering near the
        # goal at r / (1 - gamma) (about 1e4 three millimetres short), more than a success is worth at H = 10.
        # Treating the truncation as terminal makes the learner's targets agree with the reward's reading.
        "timeout_terminal": {"replay_buffer_kwargs": {"handle_timeout_termination": False}},
        **_SAC_REWARD_VARIANTS,
    },
    "mpdqn": {
        "shipped": {},
        **_SAC_REWARD_VARIANTS,
        # The reward times 1e-3 alone takes MP-DQN to 0%. Its update follows the reward's scale (MSE, Adam) but for
        # the initial weights, Adam's epsilon and the gradient clip (max_grad_norm 10, which the unscaled reward's
        # gradients exceed at every step): the clip times 1e-3 tells whether the clip is what the scaling moves.
        "sac_scale_only_clip_0.01": {"env_wrapper": _SAC_WRAPPERS[:1], "max_grad_norm": 0.01},
    },
    "continuous": {
        # the file as it ships (4-D twist, discounted reward to go, scaled and shaped reward)
        "shipped": {},
        # sac.yml's first entry (the full 6-D twist, the reward to go undiscounted, no reward wrapper), the base of
        # every variant below but the last: the rows of these variants were run with that file
        "v1": dict(_SAC_V1),
        "scaled": {**_SAC_V1, "env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
        # The paper's gamma 0.95 and memory of 10,000 are per primitive; a velocity step lasts 0.3 s of the
        # 2.55 s a primitive takes on average (the paper table's --calibrate), so the same discount per second of
        # robot time is 0.95 ** (0.3 / 2.55) = 0.994 per step and the same memory is 85,000 steps. At 0.95 per
        # step SAC looks 20 steps (3 cm at full speed) ahead, less than the distance from the reset to the hole.
        "time_matched": {**_SAC_V1, "gamma": 0.994, "buffer_size": 85_000},
        "time_matched_scaled": {**_SAC_V1, "gamma": 0.994, "buffer_size": 85_000,
                                "env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
        # Far from the goal the reward is about 1e-3 and random twists never leave that zone; potential-based
        # shaping (peg_envs.wrappers.PotentialShaping, 10 per cm of progress, the learner's gamma) pays for
        # progress from the first step and keeps the greedy policy
        "shaped": {**_SAC_V1, "env_wrapper": [{"peg_envs.wrappers.PotentialShaping": {"scale": 10.0, "gamma": 0.95}}]},
        # Three changes together, found in an exploratory run (benchmarks/baselines/sac_exploration.py, 100% after
        # 60,000 steps) and now the shipped file: the reward to go discounted at the learner's gamma (one success is
        # worth about 2e4 instead of up to 3e5), all rewards times 1e-3 (goal 1 per step) with shaping 1 per cm of
        # progress (gamma 1: pays progress only, no bonus for distance), and the twist cut to (vx, vy, vz, wz)
        "shaped_scaled_4d": {"env_kwargs": {"max_primitives": 20, "rotation_axes": "z", "reward_to_go_discount": 0.95},
                             "env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}},
                                             {"peg_envs.wrappers.PotentialShaping": {"scale": 1.0, "gamma": 1.0}}]},
        # Ablations of the shipped file: each drops one of its three changes and keeps the other two, to tell
        # which are needed. The full 6-D twist (roll and pitch rates back):
        "shipped_6d": {"env_kwargs": {"max_primitives": 20, "reward_to_go_discount": 0.95}},
        # the reward to go undiscounted (the goal reward once per step left):
        "shipped_undiscounted": {"env_kwargs": {"max_primitives": 20, "rotation_axes": "z"}},
        # no shaping (the reward scaled only):
        "shipped_unshaped": {"env_wrapper": [{"peg_envs.wrappers.ScaleReward": {"scale": 1e-3}}]},
    },
}

RUN_COLUMNS = ("method", "variant", "seed", "horizon", "trials", "success_rate", "mean_steps", "train_steps",
               "best_curve_success", "final_curve_success", "wall_s", "overrides")
CURVE_COLUMNS = ("method", "horizon", "variant", "seed", "train_steps", "primitive_equivalent", "success_rate")


def _run_key(row: dict[str, str]) -> tuple[str, ...]:
    return (row["method"], row["horizon"], row["variant"], row["seed"])


def run_pilot(method: str, variant: str, seed: int, settings: Settings, horizon: int) -> dict[str, Any]:
    """Train one pilot and evaluate it; returns its run row (and writes its rows to the CSVs)."""
    zoo.set_one_thread()
    spec = METHODS[method]
    overrides = VARIANTS[method][variant]
    setup = zoo.zoo_setup(spec, horizon, settings, overrides=dict(overrides) or None)
    cell = Cell(method, horizon, seed)
    curve: list[dict[str, Any]] = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"pilot_{method}_{variant}_{seed}_") as work:
        curve_seeds = range(PILOT_CURVE_SEED_BASE, PILOT_CURVE_SEED_BASE + settings.curve_episodes)
        callback = evaluate.curve_callback(spec, cell, settings, setup, curve, seeds=curve_seeds)
        model, env = train.train_on_square(setup, spec, seed, settings.steps(spec, settings.budget), callback, work)
        venv = zoo.make_venv(setup, spec.env_id("square"), 1, None, evaluation=True)
        if setup.normalize:
            zoo.sync_normalization(model.get_env(), venv)
        rate, mean_len = evaluate.run_trials(model, venv, range(PILOT_EVAL_SEED_BASE, PILOT_EVAL_SEED_BASE + settings.trials))
        venv.close()
        env.close()
    rates = [float(r["success_rate"]) for r in curve]
    row = {"method": method, "variant": variant, "seed": seed, "horizon": horizon, "trials": settings.trials,
           "success_rate": f"{rate:.4f}", "mean_steps": "" if mean_len is None else f"{mean_len:.2f}",
           "train_steps": model.num_timesteps, "best_curve_success": f"{max(rates):.4f}",
           "final_curve_success": f"{rates[-1]:.4f}", "wall_s": f"{time.perf_counter() - start:.1f}",
           "overrides": repr(overrides)}
    curve_rows = [{"method": method, "horizon": horizon, "variant": variant, "seed": seed,
                   "train_steps": r["train_primitives"], "primitive_equivalent": r["primitive_equivalent"],
                   "success_rate": r["success_rate"]} for r in curve]
    with store.results_lock(settings):
        store.replace_rows(settings.results_dir / "pilot_curves.csv", CURVE_COLUMNS, curve_rows,
                           lambda r: (r["method"], r.get("horizon") or "20", r["variant"], r["seed"]))
        store.replace_rows(settings.results_dir / "pilots.csv", RUN_COLUMNS, [row], _run_key)
    return row


def _worker(method: str, variant: str, seed: int, settings: Settings, horizon: int) -> str:
    log = settings.results_dir / "logs" / f"{method}_{variant}_seed{seed}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as handle, contextlib.redirect_stdout(handle), contextlib.redirect_stderr(handle):
        row = run_pilot(method, variant, seed, settings, horizon)
    return (f"{method} {variant} seed {seed}: {float(row['success_rate']):.0%} on {row['trials']} trials "
            f"(curve best {float(row['best_curve_success']):.0%}, last {float(row['final_curve_success']):.0%}), "
            f"{float(row['wall_s']):.0f} s")


def report(results: Path = RESULTS) -> str:
    rows = store.read_csv(results / "pilots.csv")
    curves = store.read_csv(results / "pilot_curves.csv")
    lines = ["| method | H | variant | seeds | final success (100 trials) per seed | mean "
             "| curve (mean of seeds, per 2,500) |", "|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for row in rows:
        groups.setdefault((row["method"], row["horizon"], row["variant"]), []).append(row)
    for (method, horizon, variant), group in groups.items():
        group.sort(key=lambda r: int(r["seed"]))
        finals = [float(r["success_rate"]) for r in group]
        by_step: dict[int, list[float]] = {}
        for r in curves:
            if r["method"] == method and (r.get("horizon") or "20") == horizon and r["variant"] == variant:
                by_step.setdefault(int(r["train_steps"]), []).append(float(r["success_rate"]))
        curve = " ".join(f"{100 * np.mean(v):.0f}" for _, v in sorted(by_step.items()))
        lines.append(f"| {method} | {horizon} | {variant} | {', '.join(r['seed'] for r in group)} | "
                     f"{', '.join(f'{100 * f:.0f}%' for f in finals)} | {100 * np.mean(finals):.1f}% | {curve} |")
    return "\n".join(lines)


def write_figure(results: Path = RESULTS) -> Path | None:
    """Draw the pilots' learning curves, one panel per method and horizon; returns the path (None: no curves)."""
    curves = store.read_csv(results / "pilot_curves.csv")
    panels: dict[tuple[str, str], dict[str, dict[float, list[float]]]] = {}
    for r in curves:
        variants = panels.setdefault((r["method"], r.get("horizon") or "20"), {})
        # continuous points fall on one primitive-equivalent grid for every seed; round away float noise
        variants.setdefault(r["variant"], {}).setdefault(round(float(r["primitive_equivalent"])), []).append(
            100 * float(r["success_rate"]))
    if not panels:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted(panels, key=lambda k: (list(VARIANTS).index(k[0]) if k[0] in VARIANTS else len(VARIANTS), int(k[1])))
    fig, axes = plt.subplots(1, len(keys), figsize=(4.6 * len(keys), 4), sharey=True, squeeze=False)
    for ax, (method, horizon) in zip(axes[0], keys):
        for variant, by_x in panels[(method, horizon)].items():
            xs = sorted(by_x)
            means = [np.mean(by_x[x]) for x in xs]
            n = max(len(v) for v in by_x.values())
            line, = ax.plot(xs, means, "-" if variant == "shipped" else "--", label=f"{variant} ({n} seed{'s' * (n > 1)})")
            ax.fill_between(xs, [min(by_x[x]) for x in xs], [max(by_x[x]) for x in xs], color=line.get_color(), alpha=0.15)
        ax.set_title(f"{METHODS[method].label if method in METHODS else method}, H = {horizon}")
        ax.set_xlabel("training primitives (or their robot time)")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=7)
    axes[0][0].set_ylabel("deterministic success on the square (%)")
    fig.text(0.5, -0.02, f"regenerate: {FIGURE_COMMAND}", ha="center", va="top", fontsize=8, color="0.4")
    path = results / "pilot_curves.png"
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    store.atomic_write_bytes(path, buffer.getvalue())
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--method", choices=sorted(VARIANTS), default="discrete")
    parser.add_argument("--variants", nargs="+", default=["shipped"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[100, 101])
    parser.add_argument("--horizon", type=int, default=TRANSFER_HORIZON)
    parser.add_argument("--budget", type=int, default=30_000, help="primitives (robot time for continuous), default 30,000")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--results-dir", type=Path, default=RESULTS, help="default: results/baselines")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--report", action="store_true")
    mode.add_argument("--list", action="store_true")
    args = parser.parse_args(argv)
    if args.list:
        for method, variants in VARIANTS.items():
            for name, overrides in variants.items():
                print(f"{method:11s} {name:20s} {overrides or '(the shipped file)'}")
        return 0
    if args.report:
        print(report(args.results_dir))
        print(f"wrote {write_figure(args.results_dir)}")
        return 0
    unknown = [v for v in args.variants if v not in VARIANTS[args.method]]
    if unknown:
        parser.error(f"unknown variant(s) {unknown} of {args.method}; known: {sorted(VARIANTS[args.method])}")
    reserved = sorted(set(args.seeds) & set(SEEDS))
    if reserved:
        parser.error(f"seeds {reserved} train the paper table; pilots tune on other seeds (e.g. 100 and up)")
    settings = Settings(args.results_dir, args.budget, 100, 2_500, 20, 0, 0)
    done = {_run_key(r) for r in store.read_csv(args.results_dir / "pilots.csv")}
    todo = [(args.method, v, s) for v in args.variants for s in args.seeds
            if (args.method, str(args.horizon), v, str(s)) not in done]
    print(f"{len(todo)} pilot runs to do ({len(done)} done before)", flush=True)
    with concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(_worker, m, v, s, settings, args.horizon): (m, v, s) for m, v, s in todo}
        for future in concurrent.futures.as_completed(futures):
            try:
                print(future.result(), flush=True)
            except Exception as error:  # one failed pilot must not stop the others
                print(f"{futures[future]}: failed: {type(error).__name__}: {error}", flush=True)
    print(report(args.results_dir))
    print(f"wrote {write_figure(args.results_dir)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
