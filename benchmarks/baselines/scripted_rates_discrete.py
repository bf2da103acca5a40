"""Success rate of the scripted policy of the discrete-primitive baseline (``DiscreteScriptedPolicy``).

    python benchmarks/baselines/scripted_rates_discrete.py SHAPE N H [POLICY_KWARGS_JSON [ENV_KWARGS_JSON]]
    python benchmarks/baselines/scripted_rates_discrete.py Square 200 20 >> results/baselines/scripted_discrete_rates.txt
    python benchmarks/baselines/scripted_rates_discrete.py Square 100 20 '{}' '{"keep_preload": false}'

Runs ``N`` episodes of ``Peg{SHAPE}Discrete-v0`` at horizon ``H``, reset with seeds 1000 to 1000 + N - 1, and
prints one line: shape, horizon, the keyword arguments, successes out of N, wall time and the first ten failed
seeds (the format of results/baselines/scripted_discrete_rates.txt and scripted_discrete_ablation.txt).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

import peg_envs  # noqa: F401  (registers the ids)
from peg_envs.scripted import DiscreteScriptedPolicy

SEED_BASE = 1000


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    shape, n, horizon = args[0], int(args[1]), int(args[2])
    policy_kwargs = json.loads(args[3]) if len(args) > 3 else {}
    env_kwargs = json.loads(args[4]) if len(args) > 4 else {}
    env = gym.make(f"Peg{shape}Discrete-v0", max_primitives=horizon, **env_kwargs)
    task: Any = env.unwrapped  # the peg env under the wrappers: its robot and the true hole
    policy = DiscreteScriptedPolicy.for_env(env, **policy_kwargs)
    successes, failed, start = 0, [], time.time()
    for seed in range(SEED_BASE, SEED_BASE + n):
        env.reset(seed=seed)
        while True:
            # the script reads the true hole: it measures what the primitives can do, not what a policy can see
            _, _, terminated, truncated, info = env.step(policy(task.robot.read_state(), task.true_hole))
            if terminated or truncated:
                break
        successes += info["is_success"]
        if not info["is_success"]:
            failed.append(seed)
    print(shape, "H", horizon, policy_kwargs, env_kwargs, "success", successes, "/", n, f"{time.time() - start:.1f}s",
          failed[:10])
    return 0


if __name__ == "__main__":
    sys.exit(main())
