"""How the paper table's committed models fail: each failed trial classified by how it ended.

    python benchmarks/failure_modes.py                                # every H = 20 square model of tsmpdqn and mpdqn
    python benchmarks/failure_modes.py --models tsmpdqn_file_schedule_H20_seed3 --shape triangle

(``python -m benchmarks.failure_modes`` from the repository root is the same command.)

Each model from ``results/models/`` runs the table's evaluation (deterministic policy, the same seeded trials
20000-20099, the same horizon and env pipeline as the paper table, ``benchmarks.experiments``), and every failed trial is put
in one class:

- ``stall``: the last ``--stall-window`` primitives each moved the peg less than ``--stall-travel`` (m or rad):
  a primitive that ends at once (typically on its force limit, set near 0) leaves the state as it was, so the
  deterministic policy picks it again until the horizon ends;
- ``safety`` (a safety stop), ``unstable`` (the simulation), ``truncated`` (the horizon ran out while moving).

For each model it prints the success rate (the table's ``success_rate``, which it should reproduce within
sampling error), the failure classes, the median tip-goal distance at the end of a failed trial and, for
stalls, the primitive type and the parameters of the repeated primitive.
"""

from __future__ import annotations

import argparse
import collections
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

if not __package__:
    # Run as a file, Python puts benchmarks/ first on the path; the package lives one level up, as under
    # `python -m benchmarks.failure_modes` from the repository root.
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from benchmarks.experiments import zoo
from benchmarks.experiments.cells import DEFAULT_RESULTS, EVAL_SEED_BASE, METHODS, SEEDS, SHAPES, Settings
from benchmarks.experiments.evaluate import play_episodes


def classify(model: Any, venv: Any, seeds: Sequence[int], stall_window: int, stall_travel: float) -> dict[str, Any]:
    """Run one deterministic trial per seed; count successes and failure classes."""
    classes: collections.Counter[str] = collections.Counter()
    distances: list[float] = []
    stall_primitives: collections.Counter[str] = collections.Counter()
    stall_params: list[np.ndarray] = []
    for steps in play_episodes(model, venv, seeds):
        action, reward, info = steps[-1]
        travels = [float(np.max(np.abs(i.get("travel", 0.0)))) for _, _, i in steps]
        if info.get("is_success"):
            classes["success"] += 1
            continue
        # reward = 10 ** (3 - d) with d in cm (docs/envs/peg_in_hole.md); 0 only on an unstable step
        distances.append(3 - np.log10(reward) if reward > 0 else float("nan"))
        if info.get("safety_stop"):
            classes["safety"] += 1
        elif info.get("unstable"):
            classes["unstable"] += 1
        elif len(travels) >= stall_window and max(travels[-stall_window:]) < stall_travel:
            classes["stall"] += 1
            primitive = info.get("primitive", "?")
            stall_primitives[str(primitive)] += 1
            last_action = action[0] if isinstance(action, list) else action  # one (k, x) per env
            if isinstance(last_action, tuple) and len(last_action) == 2:
                stall_params.append(np.asarray(last_action[1]).reshape(-1))
        else:
            classes["truncated"] += 1
    return {"trials": len(seeds), "classes": classes, "distances": distances, "stall_primitives": stall_primitives,
            "stall_params": stall_params}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--models", nargs="+", default=[f"{m}_H20_seed{s}" for m in ("tsmpdqn", "mpdqn") for s in SEEDS],
                        help="cell names under results/models (default: the H = 20 square models of tsmpdqn and mpdqn)")
    parser.add_argument("--shape", choices=SHAPES, default="square")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--stall-window", type=int, default=5, help="primitives (default 5)")
    parser.add_argument("--stall-travel", type=float, default=5e-4, help="m or rad per primitive (default 5e-4)")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS)
    args = parser.parse_args(argv)
    zoo.set_one_thread()
    settings = Settings(args.results_dir, 30_000, args.trials, 2_500, 20, 0, 0)
    print(f"| model | {args.shape} success | stall | truncated | safety | unstable | median end distance of failures (cm) "
          "| stalled on |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.models:
        method, horizon = name.split("_H")[0], int(name.split("_H")[1].split("_")[0])
        spec = METHODS[method]
        path = settings.models_dir / f"{name}.zip"
        if not path.is_file():
            print(f"| {name} | (no model at {path}) | | | | | | |")
            continue
        setup = zoo.zoo_setup(spec, horizon, settings)
        model = setup.algo_class.load(path, device="cpu")
        venv = zoo.committed_eval_venv(setup, path, spec.env_id(args.shape))
        seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + args.trials)
        out = classify(model, venv, seeds, args.stall_window, args.stall_travel)
        venv.close()
        c = out["classes"]
        stalled = ", ".join(f"{k} x{n}" for k, n in out["stall_primitives"].most_common())
        if out["stall_params"]:
            median_params = np.median(np.stack(out["stall_params"]), axis=0)
            stalled += f" (median parameter vector [{', '.join(f'{v:.2f}' for v in median_params)}])"
        median = f"{np.nanmedian(out['distances']):.2f}" if out["distances"] else "-"
        print(f"| {name} | {c['success'] / out['trials']:.0%} | {c['stall']} | {c['truncated']} | {c['safety']} | "
              f"{c['unstable']} | {median} | {stalled or '-'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
