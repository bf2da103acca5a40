"""Tests of the simulated peg-in-hole envs, the primitives and the primitive controller."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import peg_envs
from peg_envs.primitives import PARAM_HIGH, PARAM_LOW, PrimitiveType
from peg_envs.scripted import ScriptedPolicy

SIM_IDS = peg_envs.SIM_ENV_IDS
# a hole exactly where it is said to be, the peg above its centre and aligned
ALIGNED = {"hole_noise_std": (0.0, 0.0, 0.0), "start_xy_range": 0.0, "start_yaw_range": 0.0}


def translation(v, f_lim=5.0) -> tuple[int, np.ndarray]:
    x = np.zeros(9, dtype=np.float32)
    x[0:3], x[3] = v, f_lim
    return int(PrimitiveType.TRANSLATION), x


def rotation(w, f_lim=5.0) -> tuple[int, np.ndarray]:
    x = np.zeros(9, dtype=np.float32)
    x[4:7], x[7] = w, f_lim
    return int(PrimitiveType.ROTATION), x


def insertion(f_lim=5.0) -> tuple[int, np.ndarray]:
    x = np.zeros(9, dtype=np.float32)
    x[8] = f_lim
    return int(PrimitiveType.INSERTION), x


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.action_parameter_sizes == (4, 4, 1)
    assert sum(env.unwrapped.action_parameter_sizes) == env.action_space[1].shape[0]
    env.close()


@pytest.mark.parametrize(
    "module, heavy",
    [
        # registering the ids imports not even mujoco
        ("peg_envs", ("mujoco", "torch", "stable_baselines3", "sb3_hybrid")),
        # the envs themselves need mujoco but no RL library
        ("peg_envs.wrappers", ("torch", "stable_baselines3", "sb3_hybrid")),
        ("peg_envs.real", ("torch", "stable_baselines3", "sb3_hybrid")),
    ],
)
def test_import_is_cheap_and_independent(module, heavy):
    code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_robots_never_import_the_envs():
    """The robot layer sits below the envs: no module of peg_envs/robots imports an env module, even lazily."""
    import ast
    from pathlib import Path

    envs = {"peg_envs.env_base", "peg_envs.actions", "peg_envs.peg_in_hole", "peg_envs.velocity", "peg_envs.real",
            "peg_envs.wrappers", "peg_envs.scripted"}
    robots = Path(peg_envs.__file__).parent / "robots"
    for path in sorted(robots.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):  # "from peg_envs import real" names peg_envs.real too
                names = {node.module or "", *(f"{node.module}.{alias.name}" for alias in node.names)}
            else:
                continue
            bad = sorted(names & envs)
            assert not bad, f"{path.name}:{node.lineno} imports {bad}"


def test_rgb_array_render():
    code = (
        "import gymnasium as gym, peg_envs\n"
        "env = gym.make('PegSquare-v0', render_mode='rgb_array', width=160, height=120)\n"
        "env.reset(seed=0); f = env.render(); print(f.shape, f.dtype, int(f.std() > 1))"
    )
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[-2] == "(120, 160, 3) uint8 1"


def test_same_seed_same_trajectory():
    def rollout(seed):
        env = gym.make("PegSquare-v0", robot_kwargs={"force_noise": 0.05, "torque_noise": 0.001})
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(123)
        out = [obs]
        for _ in range(6):
            obs, reward, term, trunc, info = env.step(env.action_space.sample())
            out += [obs, np.array([reward]), info["true_hole_pose"]]
            if term or trunc:
                break
        return np.concatenate(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_reset_distribution_matches_the_paper():
    env = gym.make("PegSquare-v0").unwrapped
    poses, holes = [], []
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        poses.append(obs[:6])
        holes.append(info["true_hole_pose"])
        assert np.abs(obs[12:]).max() < 1e-6  # tared at rest
    poses, holes = np.array(poses), np.array(holes)
    assert np.allclose(poses[:, 2], 3.0, atol=1e-3)  # 30 mm above the nominal hole, in cm
    assert np.abs(poses[:, :2]).max() <= 3.0 and np.abs(poses[:, :2]).max() > 2.7
    assert np.abs(poses[:, 5]).max() <= 10.0 and np.abs(poses[:, 5]).max() > 9.0
    assert 1.5e-3 < holes[:, 0].std() < 2.5e-3 and 1.5e-3 < holes[:, 1].std() < 2.5e-3
    assert math.radians(0.4) < holes[:, 3].std() < math.radians(0.6)


def test_free_translation_and_rotation_exit_on_travel():
    env = gym.make("PegSquare-v0", **ALIGNED).unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(translation([1.0, 0.0, 0.0]))
    assert info["exit_reason"] == "travel" and info["travel"] == pytest.approx(0.025, abs=2e-4)
    assert info["duration"] == pytest.approx(5.0, rel=0.1)  # 25 mm at 0.5 cm/s
    _, _, _, _, info = env.step(rotation([0.0, 0.0, -1.0]))
    assert info["exit_reason"] == "travel" and info["travel"] == pytest.approx(math.radians(4.0), abs=math.radians(0.05))


def test_translation_into_a_wall_stops_on_force_near_f_lim():
    env = gym.make("PegSquare-v0", start_height=-0.01, **ALIGNED).unwrapped  # start 10 mm deep in the hole
    env.reset(seed=0)
    for f_lim in (1.0, 3.0):
        _, _, _, _, info = env.step(translation([0.0, 1.0, 0.0], f_lim))
        assert info["exit_reason"] == "force"
        assert 0.6e-3 < info["travel"] < 3e-3  # the 0.7 mm gap plus compliance, then back the other way
        env.step(translation([0.0, -1.0, 0.0], 0.5))  # back off the wall
    # the force seen at the exit, before the stop relaxed it
    env.reset(seed=0)
    state0 = env.robot.read_state()
    from peg_envs.primitives import make_primitive

    result = env.controller.run(make_primitive(*translation([0.0, 1.0, 0.0], 2.0)))
    assert result.exit_reason == "force" and result.state.position[1] > state0.position[1]


def test_force_at_the_exit_is_near_f_lim():
    from peg_envs.controller import PrimitiveController
    from peg_envs.primitives import make_primitive

    env = gym.make("PegSquare-v0", start_height=-0.01, **ALIGNED).unwrapped
    env.reset(seed=0)
    seen = []

    class Spy:  # records the wrench the controller tested last, through the Robot interface only
        def __getattr__(self, name):
            return getattr(env.robot, name)

        def command_twist(self, twist):
            state = env.robot.command_twist(twist)
            seen.append(state.force.copy())
            return state

    result = PrimitiveController(Spy(), env.controller.workspace).run(make_primitive(*translation([0.0, 1.0, 0.0], 2.0)))
    assert result.exit_reason == "force"
    assert 2.0 < abs(seen[-1][1]) < 2.6
    assert abs(seen[-2][1]) <= 2.0


def test_aligned_insertion_reaches_the_bottom_and_succeeds():
    env = gym.make("PegSquare-v0", start_height=0.004, **ALIGNED).unwrapped
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(insertion(5.0))
    assert info["exit_reason"] == "force" and info["is_success"] and terminated and not truncated
    assert obs[2] == pytest.approx(-2.0, abs=0.02)  # tip at the bottom, 20 mm below the top surface
    # goal reward for this primitive and the 19 left in the budget: inserting pays more than hovering near
    assert reward > 900.0 * 20


def test_success_without_reward_to_go_pays_the_goal_reward_once():
    env = gym.make("PegSquare-v0", start_height=0.004, success_reward_to_go=False, **ALIGNED).unwrapped
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(insertion(5.0))
    assert info["is_success"] and terminated and 900.0 < reward <= 1000.0


def test_insertion_with_the_yaw_off_by_four_degrees_jams():
    env = gym.make("PegSquare-v0", start_height=0.004, **ALIGNED).unwrapped
    env.reset(seed=0)
    env.step(rotation([0.0, 0.0, 1.0]))  # 4 degrees, beyond the 1.4 mm clearance's ~1.6 degrees
    _, _, terminated, _, info = env.step(insertion(5.0))
    assert info["exit_reason"] == "force" and not info["is_success"] and not terminated
    assert info["travel"] < 0.006


def test_insertion_onto_the_surface_stops_and_fails():
    env = gym.make("PegSquare-v0", start_height=0.004, start_xy_range=0.0, hole_noise_std=(0.0, 0.0, 0.0),
                   start_yaw_range=0.0).unwrapped
    env.reset(seed=0)
    env.step(translation([1.0, 0.0, 0.0]))  # 25 mm aside, above the wall
    _, reward, terminated, _, info = env.step(insertion(1.0))
    assert info["exit_reason"] == "force" and not info["is_success"] and not terminated
    assert info["travel"] == pytest.approx(0.004, abs=5e-4)
    assert reward < 10.0


def test_timeout_safety_and_no_motion_exits():
    env = gym.make("PegSquare-v0", primitive_timeout=0.5, **ALIGNED).unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(translation([1.0, 0.0, 0.0]))
    assert info["exit_reason"] == "timeout" and info["travel"] == pytest.approx(2.5e-3, rel=0.15)
    _, _, terminated, _, info = env.step(translation([0.0, 0.0, 0.0]))
    assert info["exit_reason"] == "no_motion" and info["travel"] == 0.0 and not terminated

    env = gym.make("PegSquare-v0", **ALIGNED).unwrapped  # upwards out of the 60 mm high workspace
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(translation([0.0, 0.0, 1.0]))
    assert info["exit_reason"] == "travel" and not terminated
    _, _, terminated, _, info = env.step(translation([0.0, 0.0, 1.0]))
    assert info["exit_reason"] == "safety" and info["safety_stop"] and terminated and "workspace" in info["detail"]

    env = gym.make("PegSquare-v0", start_height=0.004, safety_force=3.0, **ALIGNED).unwrapped
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(insertion(5.0))  # 5 N is above this safety force
    assert info["exit_reason"] == "safety" and terminated and "wrench" in info["detail"]


def test_bad_actions():
    env = gym.make("PegSquare-v0", **ALIGNED).unwrapped
    env.reset(seed=0)
    x = np.zeros(9, dtype=np.float32)
    for bad in [(3, x), (-1, x), (1.5, x), (0, np.zeros(4)), (0, np.full(9, np.nan)), (0,), "translate"]:
        with pytest.raises(ValueError):
            env.step(bad)
    # finite parameters outside the Box are clipped: the same as the clipped action
    wild = np.array([40.0, 0.0, 0.0, 99.0, 0, 0, 0, -3.0, 7.0], dtype=np.float32)
    clipped = np.clip(wild, PARAM_LOW, PARAM_HIGH)
    obs_a, *_ = env.step((0, wild))
    env.reset(seed=0)
    obs_b, *_ = env.step((0, clipped))
    np.testing.assert_array_equal(obs_a, obs_b)
    with pytest.raises(RuntimeError):  # stepping a finished episode
        env = gym.make("PegSquare-v0", max_primitives=1).unwrapped
        env.reset(seed=0)
        env.step(translation([1.0, 0.0, 0.0]))
        env.step(translation([1.0, 0.0, 0.0]))


@pytest.mark.parametrize("break_it", ["nan", "penetration"])
def test_unstable_simulation_ends_the_episode_and_reset_recovers(break_it, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory
    env = gym.make("PegSquare-v0", **ALIGNED).unwrapped
    env.reset(seed=0)
    if break_it == "nan":
        env.robot.data.qvel[0] = np.nan
    else:  # teleport the peg 5 mm deep into a wall
        env.robot.data.qpos[0] = env.peg_shape.hole_apothem + 0.005
        env.robot.data.qpos[2] = -0.01
        env.robot.data.act[:] = env.robot.data.qpos[:6]
    obs, reward, terminated, _, info = env.step(translation([0.0, 0.0, -1.0]))
    assert info["unstable"] and info["exit_reason"] == "fault" and terminated and reward == 0.0
    assert env.observation_space.contains(obs)
    obs, info = env.reset(seed=1)
    assert not info["unstable"]
    _, _, _, _, info = env.step(translation([1.0, 0.0, 0.0]))
    assert info["exit_reason"] == "travel" and not info["unstable"]


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_scripted_policy_knowing_the_hole_succeeds(env_id):
    env = gym.make(env_id).unwrapped
    policy = ScriptedPolicy(env.peg_shape, env.primitive_config)
    successes, episodes = 0, 20
    for seed in range(episodes):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(policy(env.robot.read_state(), env.true_hole))
            done = terminated or truncated
        successes += info["is_success"]
    assert successes >= 0.95 * episodes


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_observations_stay_in_the_space_under_random_actions(env_id):
    env = gym.make(env_id)
    env.action_space.seed(0)
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs), obs
            assert np.isfinite(reward) and 0.0 <= reward <= 1000.0 * env.unwrapped.max_primitives
            assert info["exit_reason"] in {"force", "travel", "timeout", "safety", "fault", "no_motion"}
            done = terminated or truncated


def test_truncation_after_max_primitives():
    env = gym.make("PegSquare-v0", max_primitives=3, **ALIGNED)
    env.reset(seed=0)
    flags = [env.step(rotation([0.0, 0.0, s]))[2:4] for s in (1.0, -1.0, 1.0)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_low_pass_filter_smooths_sensor_noise():
    def force_std(**robot_kwargs):
        env = gym.make("PegSquare-v0", robot_kwargs=robot_kwargs, **ALIGNED).unwrapped
        env.reset(seed=0)
        return np.std([env.robot.command_twist(np.zeros(6)).force[2] for _ in range(200)])

    raw, filtered = force_std(force_noise=0.2), force_std(force_noise=0.2, filter_cutoff=2.0)
    assert 0.15 < raw < 0.25 and filtered < 0.5 * raw
