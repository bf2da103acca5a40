"""Primitives per second of PegSquare-v0 under random actions, against bare MuJoCo physics.

The env runs ``--primitives`` random primitives (resetting when an episode ends). After each primitive, a
second ``MjData`` is set to the physics state before it and runs the same number of ``mj_step`` calls on the
same model with the primitive's twist: both loops integrate the same contacts, interleaved
primitive by primitive so that the machine's noise falls on both alike. Prints primitives/s, physics
steps/s of both loops and the ratio env time / bare physics time (target <= 1.3).

``--split`` also times the env's own ``mj_step`` calls, which splits the env's excess over the bare loop into
physics that costs more in short calls between Python work, and the Python itself (the timer adds about
0.2 us per call to the env's time).

    python benchmarks/env_throughput.py [--primitives 400] [--seed 0] [--split]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import mujoco
import numpy as np

import peg_envs.robots.mujoco_robot  # also registers the ids
from peg_envs.primitives import make_primitive, validate_action


class TimedMujoco:
    """The ``mujoco`` module as the simulated robot sees it, with the time of its ``mj_step`` calls summed.

    :param clock: the clock they are timed with (seconds)
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.step_seconds = 0.0
        self.clock = clock

    def __getattr__(self, name: str) -> object:
        return getattr(mujoco, name)

    def mj_step(self, *args: object) -> None:
        start = self.clock()
        mujoco.mj_step(*args)
        self.step_seconds += self.clock() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--primitives", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", action="store_true", help="also time the env's own mj_step calls")
    args = parser.parse_args()
    timed = TimedMujoco()
    if args.split:
        peg_envs.robots.mujoco_robot.mujoco = timed  # type: ignore[assignment]

    env = gym.make("PegSquare-v0")
    robot = env.unwrapped.robot  # type: ignore[attr-defined]
    model, data = robot.model, robot.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    before = np.empty(mujoco.mj_stateSize(model, spec))
    bare = mujoco.MjData(model)  # the bare loop's own data: the env's is never touched
    env.action_space.seed(args.seed)
    env_time, bare_time, steps = 0.0, 0.0, 0
    env.reset(seed=args.seed)
    for _ in range(args.primitives):
        action = env.action_space.sample()
        mujoco.mj_getState(model, data, before, spec)
        t0_sim = data.time
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        env_time += time.perf_counter() - t0
        n = round((data.time - t0_sim) / model.opt.timestep)
        steps += n
        # The same number of physics steps from the same state, right after: both loops see the same machine noise.
        twist = make_primitive(*validate_action(action)).twist
        mujoco.mj_setState(model, bare, before, spec)
        bare.ctrl[:] = np.concatenate([twist, twist])  # world twist as joint rates: exact for translations, close for rotation
        t0 = time.perf_counter()
        mujoco.mj_step(model, bare, n)
        bare_time += time.perf_counter() - t0
        if terminated or truncated:
            t0 = time.perf_counter()
            env.reset()
            env_time += time.perf_counter() - t0

    print(f"env:  {args.primitives} primitives, {steps} physics steps in {env_time:.3f} s: "
          f"{args.primitives / env_time:.1f} primitives/s, {steps / env_time:.0f} steps/s")
    print(f"bare: {steps} mj_step in {bare_time:.3f} s: {steps / bare_time:.0f} steps/s")
    if args.split:
        in_env = timed.step_seconds
        print(f"the env's own mj_step calls: {in_env:.3f} s ({in_env / bare_time:.2f}x the bare loop's); "
              f"the rest of the env's time: {env_time - in_env:.3f} s")
    ratio = env_time / bare_time
    print(f"ratio env time / bare physics time: {ratio:.2f} (target <= 1.30: {'met' if ratio <= 1.3 else 'MISSED'})")


if __name__ == "__main__":
    main()
