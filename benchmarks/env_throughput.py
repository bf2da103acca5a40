"""Primitives per second of PegSquare-v0 under random actions, against bare MuJoCo physics.

The env runs ``--primitives`` random primitives (resetting when an episode ends). For each primitive the
physics state and the commanded twist are recorded; the bare loop then restores each state and runs the
same number of ``mj_step`` calls on the same model, so both loops integrate the same contacts. Prints
primitives/s, physics steps/s of both loops and the ratio env time / bare physics time.

    python benchmarks/env_throughput.py [--primitives 400] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import peg_envs  # noqa: F401  (registers the ids)
from peg_envs.primitives import make_primitive, validate_action


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--primitives", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make("PegSquare-v0")
    robot = env.unwrapped.robot
    model, data = robot.model, robot.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    env.action_space.seed(args.seed)
    chunks: list[tuple[np.ndarray, np.ndarray, int]] = []
    env_time, steps = 0.0, 0
    env.reset(seed=args.seed)
    for _ in range(args.primitives):
        action = env.action_space.sample()
        state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state, spec)
        t0_sim = data.time
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        env_time += time.perf_counter() - t0
        n = round((data.time - t0_sim) / model.opt.timestep)
        twist = make_primitive(*validate_action(action)).twist
        chunks.append((state, np.concatenate([twist, twist]), n))
        steps += n
        if terminated or truncated:
            t0 = time.perf_counter()
            env.reset()
            env_time += time.perf_counter() - t0

    bare_time = 0.0
    for state, ctrl, n in chunks:
        mujoco.mj_setState(model, data, state, spec)
        data.ctrl[:] = ctrl  # world twist as joint rates: exact for translations, close for small rotations
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, n)
        bare_time += time.perf_counter() - t0

    print(f"env:  {args.primitives} primitives, {steps} physics steps in {env_time:.3f} s: "
          f"{args.primitives / env_time:.1f} primitives/s, {steps / env_time:.0f} steps/s")
    print(f"bare: {steps} mj_step in {bare_time:.3f} s: {steps / bare_time:.0f} steps/s")
    print(f"ratio env time / bare physics time: {env_time / bare_time:.2f}")


if __name__ == "__main__":
    main()
