"""Success rate of the scripted policy of the velocity-control baseline (``VelocityScriptedPolicy``).

    python benchmarks/baselines/scripted_rates_velocity.py SHAPE N H [ROTATION_AXES]
    python benchmarks/baselines/scripted_rates_velocity.py Square 100 20 >> results/baselines/scripted_velocity_rates.txt

Runs ``N`` episodes of ``Peg{SHAPE}Velocity-v0`` at horizon ``H`` with ``rotation_axes`` (default ``xyz``;
hyperparams/sac.yml uses ``z``), reset with seeds 1000 to 1000 + N - 1, and prints one line: shape, axes, horizon,
successes out of N, mean steps, wall time and the first five failures (seed, exit reason, tip minus hole in mm),
the format of results/baselines/scripted_velocity_rates.txt.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import peg_envs  # noqa: F401  (registers the ids)
from peg_envs.scripted import VelocityScriptedPolicy

SEED_BASE = 1000


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    shape, n, horizon = args[0], int(args[1]), int(args[2])
    axes = args[3] if len(args) > 3 else "xyz"
    env = gym.make(f"Peg{shape}Velocity-v0", max_primitives=horizon, rotation_axes=axes)
    task: Any = env.unwrapped  # the peg env under the wrappers: its robot and the true hole
    policy = VelocityScriptedPolicy.for_env(env)
    successes, failed, lengths, start = 0, [], [], time.time()
    for seed in range(SEED_BASE, SEED_BASE + n):
        env.reset(seed=seed)
        steps = 0
        while True:
            _, _, terminated, truncated, info = env.step(policy(task.robot.read_state(), task.true_hole))
            steps += 1
            if terminated or truncated:
                break
        successes += info["is_success"]
        lengths.append(steps)
        if not info["is_success"]:
            offset_mm = (task.robot.read_state().position - task.true_hole.position) * 1e3
            failed.append((seed, info["exit_reason"], np.round(offset_mm, 2).tolist()))
    print(shape, "velocity", f"rotation_axes={axes}", "H", horizon, "success", successes, "/", n, "mean steps",
          np.mean(lengths), f"{time.time() - start:.1f}s", failed[:5])
    return 0


if __name__ == "__main__":
    sys.exit(main())
