"""Gradient steps per second of TSMPDQN and MPDQN against SB3's TD3, and the batched multi-pass forward against a loop.

All algorithms get the same networks (2 x 128 ReLU), batch (128), one torch thread and the same
process; their replay buffers are filled with the same number of random transitions first, then
``train()`` is timed alone. Rounds alternate between the contenders so that machine noise hits all of
them; the printed ratios are medians over rounds of per-round ratios. Targets: TSMPDQN >= 1.0x and
MPDQN >= 1.3x TD3 at equal policy delay (1), printed for the default (eager) path and for
``compile_updates=True`` (compiled during the warm-up, not timed). The multi-pass forward of one Q-network (all K passes in one
batched call) is also timed against a Python loop over K, for the record.

Usage: ``python benchmarks/algo_throughput.py [--rounds 20] [--steps 100]`` (the machine's noise is large: many short
rounds, each contender timed in every round, the order rotating between rounds).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3

from sb3_hybrid import MPDQN, TSMPDQN
from sb3_hybrid.common.spaces import hybrid_action_layout
from sb3_hybrid.tsmpdqn.policies import MultiPassQEnsemble

OBS_DIM, N_DISCRETE, PARAMS_PER_ACTION, BATCH = 18, 3, 3, 128


class _RandomEnv(gym.Env):
    """Observation Box(18) (the peg envs' size) with any action space; random observations, zero reward."""

    def __init__(self, action_space: spaces.Space):
        self.observation_space = spaces.Box(-1.0, 1.0, (OBS_DIM,), dtype=np.float32)
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, False, False, {}


def _hybrid_env() -> _RandomEnv:
    box = spaces.Box(-1.0, 1.0, (N_DISCRETE * PARAMS_PER_ACTION,), dtype=np.float32)
    return _RandomEnv(spaces.Tuple((spaces.Discrete(N_DISCRETE), box)))


def _box_env() -> _RandomEnv:
    return _RandomEnv(spaces.Box(-1.0, 1.0, (N_DISCRETE * PARAMS_PER_ACTION,), dtype=np.float32))


def _steps_per_second(model: Any, steps: int) -> float:
    start = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=BATCH)
    return steps / (time.perf_counter() - start)


def _filled(model: Any, n: int = 1000) -> Any:
    model.learn(n)  # learning_starts = n: only random transitions, no training yet
    return model


def _forward_per_second(fn: Callable[[], th.Tensor], repeats: int) -> float:
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return repeats / (time.perf_counter() - start)


def _multi_pass_rates(layout: Any, width: int, rounds: int, forwards: int) -> tuple[list[float], list[float]]:
    """Forwards per second of the batched multi-pass Q-network and of a loop of K plain forwards, per round."""
    net = MultiPassQEnsemble(OBS_DIM, layout, [width, width])
    features, parameters = th.randn(BATCH, OBS_DIM), th.randn(BATCH, layout.n_parameters)
    mask = th.as_tensor(layout.parameter_mask())

    def batched() -> th.Tensor:
        return net(features, parameters)[0]

    def looped() -> th.Tensor:
        passes = [net.joint_pass(features, parameters * mask[k])[0, :, k] for k in range(layout.n_discrete)]
        return th.stack(passes, dim=1)

    assert th.allclose(batched(), looped(), atol=1e-5)
    batched_rates, looped_rates = [], []
    with th.no_grad():
        for _ in range(rounds):
            batched_rates.append(_forward_per_second(batched, forwards))
            looped_rates.append(_forward_per_second(looped, forwards))
    return batched_rates, looped_rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=20, help="alternating measurement rounds")
    parser.add_argument("--steps", type=int, default=100, help="gradient steps per round and contender")
    parser.add_argument("--forwards", type=int, default=2000, help="forward passes per round in the multi-pass test")
    args = parser.parse_args()
    th.set_num_threads(1)

    common: dict[str, Any] = {
        "learning_starts": 1000,
        "batch_size": BATCH,
        "policy_kwargs": {"net_arch": [128, 128]},
        "seed": 0,
    }
    contenders = {
        "TSMPDQN": _filled(TSMPDQN("MlpPolicy", _hybrid_env(), **common)),
        "MPDQN": _filled(MPDQN("MlpPolicy", _hybrid_env(), **common)),
        "TSMPDQN compiled": _filled(TSMPDQN("MlpPolicy", _hybrid_env(), compile_updates=True, **common)),
        "MPDQN compiled": _filled(MPDQN("MlpPolicy", _hybrid_env(), compile_updates=True, **common)),
        "TD3 (policy_delay=1)": _filled(TD3("MlpPolicy", _box_env(), policy_delay=1, **common)),
        "TD3 (default delay 2)": _filled(TD3("MlpPolicy", _box_env(), **common)),
    }
    rates: dict[str, list[float]] = {name: [] for name in contenders}
    names = list(contenders)
    for name in names:  # warm-up: first calls allocate (and compile, for compile_updates=True)
        contenders[name].train(gradient_steps=10, batch_size=BATCH)
    for round_index in range(args.rounds):
        # Rotate the order, so that no contender always runs right after the same neighbour.
        shift = round_index % len(names)
        for name in names[shift:] + names[:shift]:
            rates[name].append(_steps_per_second(contenders[name], args.steps))

    layout = hybrid_action_layout(_hybrid_env().action_space)
    forward_rates = {width: _multi_pass_rates(layout, width, args.rounds, args.forwards) for width in (128, 64, 32)}

    print(f"torch {th.__version__}, threads {th.get_num_threads()}, batch {BATCH}, net 2x128, K={N_DISCRETE}")
    for name, values in rates.items():
        rounds = ", ".join(f"{v:.0f}" for v in values)
        print(f"{name:24s} {statistics.median(values):8.1f} gradient steps/s (rounds: {rounds})")
    base = statistics.median(rates["TD3 (policy_delay=1)"])
    for name, target in (("TSMPDQN", 1.0), ("MPDQN", 1.3), ("TSMPDQN compiled", 1.0), ("MPDQN compiled", 1.3)):
        ratios = [a / b for a, b in zip(rates[name], rates["TD3 (policy_delay=1)"], strict=True)]
        ratio = statistics.median(ratios)
        verdict = "met" if ratio >= target else "MISSED"
        print(f"ratio {name} / TD3 (policy_delay=1): {ratio:.2f}x (target >= {target:.2f}x: {verdict})")
    ratios_default = [t / d for t, d in zip(rates["TSMPDQN"], rates["TD3 (default delay 2)"], strict=True)]
    print(f"ratio TSMPDQN / TD3 (default delay 2): {statistics.median(ratios_default):.2f}x")
    print(f"  (TD3 policy_delay=1 median {base:.1f} steps/s)")
    for width, (batched, looped) in forward_rates.items():
        ratio = statistics.median(b / lo for b, lo in zip(batched, looped, strict=True))
        print(
            f"multi-pass forward, 2x{width}: batched {statistics.median(batched):7.0f}/s, loop over K "
            f"{statistics.median(looped):7.0f}/s, ratio {ratio:.2f}x"
        )


if __name__ == "__main__":
    main()
