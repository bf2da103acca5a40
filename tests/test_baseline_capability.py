"""The baselines can solve the task: scripted policies that know the true hole pose and act only through each
baseline's action interface (the discrete-primitive table, the velocity twist) insert the peg.

The rates over 200 seeds are in docs/envs/baselines.md; here a handful of seeds keeps the suite fast.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import peg_envs  # noqa: F401 - registers the ids
from peg_envs.primitives import PrimitiveType
from peg_envs.scripted import DiscreteScriptedPolicy, VelocityScriptedPolicy, peg_fits
from peg_envs.wrappers import DiscretePrimitives

SEEDS = range(1000, 1006)  # not the paper-table seeds 0-4
SHAPES = ("Square", "Triangle", "Pentagon")


def run_episode(env: gym.Env, policy, seed: int) -> tuple[bool, int]:
    env.reset(seed=seed)
    u = env.unwrapped
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(policy(u.robot.read_state(), u.true_hole))
        n += 1
        if terminated or truncated:
            return bool(info["is_success"]), n


def index_of(env: gym.Env, kind: PrimitiveType, axis: str, sign: int, speed: float, f_lim: float) -> int:
    wrapper = env
    while not isinstance(wrapper, DiscretePrimitives):
        wrapper = wrapper.env
    wanted = (kind, axis, sign, speed, f_lim)
    return next(i for i, s in enumerate(wrapper.specs) if (s.kind, s.axis, s.sign, s.speed, s.f_lim) == wanted)


@pytest.mark.parametrize("shape", SHAPES)
def test_scripted_policy_solves_the_discrete_baseline(shape):
    env = gym.make(f"Peg{shape}Discrete-v0")  # H = 20
    policy = DiscreteScriptedPolicy.for_env(env)
    results = [run_episode(env, policy, seed) for seed in SEEDS]
    assert all(ok for ok, _ in results), results
    assert all(n <= 20 for _, n in results)
    env.close()


def test_scripted_discrete_policy_at_h10():
    env = gym.make("PegSquareDiscrete-v0", max_primitives=10)
    policy = DiscreteScriptedPolicy.for_env(env)
    assert sum(run_episode(env, policy, seed)[0] for seed in SEEDS) >= 5
    env.close()


def test_the_earlier_discrete_interface_cannot_solve_the_task():
    """The evidence for the interface change: with a stop that releases the contact and slow primitives
    that move the full 25 mm, the same policy slides over the hole and never inserts."""
    env = gym.make("PegSquareDiscrete-v0", keep_preload=False, scale_timeout=True)
    policy = DiscreteScriptedPolicy.for_env(env)
    assert not any(run_episode(env, policy, seed)[0] for seed in SEEDS)
    env.close()


def test_a_stop_keeps_the_contact_preload_only_when_asked():
    forces = {}
    for keep in (False, True):
        env = gym.make("PegSquareDiscrete-v0", keep_preload=keep, hole_noise_std=(0.0, 0.0, 0.0), start_height=0.004,
                       start_xy_range=0.0, start_yaw_range=0.0)
        env.reset(seed=0)
        env.step(index_of(env, PrimitiveType.TRANSLATION, "x", 1, 1.0, np.inf))  # 25 mm aside, above the rim
        _, _, _, _, info = env.step(index_of(env, PrimitiveType.INSERTION, "z", -1, 1.0, 3.0))
        assert info["exit_reason"] == "force"
        forces[keep] = float(env.unwrapped.robot.read_state().force[2])
        env.close()
    assert abs(forces[False]) < 0.2  # re-anchored where it stopped: the contact is released
    assert forces[True] > 2.0  # the set-point stayed inside the surface: it still presses with about f_lim


def test_hybrid_env_keeps_releasing_the_preload():
    """The hybrid envs run the paper table: their robot keeps the default stop, trajectory for trajectory."""
    runs = []
    for robot_kwargs in (None, {"stop_keeps_preload": False}):
        env = gym.make("PegSquare-v0", robot_kwargs=robot_kwargs)
        assert env.unwrapped.robot.stop_keeps_preload is False
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(3)
        trace = [obs]
        for _ in range(8):
            x = rng.uniform([-1, -1, -1, 0, -1, -1, -1, 0, 0], [1, 1, 1, 5, 1, 1, 1, 5, 5]).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step((int(rng.integers(3)), x))
            trace += [obs, np.array([reward])]
            if terminated or truncated:
                break
        runs.append(np.concatenate(trace))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("horizon", [20, 10])
def test_scripted_policy_solves_the_velocity_baseline(shape, horizon):
    env = gym.make(f"Peg{shape}Velocity-v0", max_primitives=horizon)
    policy = VelocityScriptedPolicy.for_env(env)
    results = [run_episode(env, policy, seed) for seed in SEEDS[:3]]
    assert all(ok for ok, _ in results), results
    env.close()


@pytest.mark.parametrize("shape", SHAPES)
def test_scripted_policy_solves_the_velocity_baseline_without_roll_and_pitch(shape):
    env = gym.make(f"Peg{shape}Velocity-v0", rotation_axes="z")  # the twist sac.yml trains with
    assert env.action_space.shape == (4,)
    policy = VelocityScriptedPolicy.for_env(env)
    results = [run_episode(env, policy, seed) for seed in SEEDS[:3]]
    assert all(ok for ok, _ in results), results
    env.close()


def test_peg_fits():
    from peg_envs.geometry import SQUARE

    assert peg_fits(SQUARE, np.zeros(2), 0.0)
    assert peg_fits(SQUARE, np.array([0.0006, -0.0006]), 0.0)  # inside the 0.7 mm gap per side
    assert not peg_fits(SQUARE, np.array([0.0009, 0.0]), 0.0)
    assert not peg_fits(SQUARE, np.zeros(2), np.radians(3.0))  # a corner beyond the wall
