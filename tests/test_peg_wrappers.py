"""Tests of the paper's two non-hybrid baselines (peg_envs.wrappers): discrete primitives and velocity control."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import peg_envs
from peg_envs.primitives import PrimitiveType
from peg_envs.wrappers import DiscretePrimitives, discrete_primitive_specs

NEW_IDS = peg_envs.DISCRETE_ENV_IDS + peg_envs.VELOCITY_ENV_IDS
# a hole exactly where it is said to be, the peg above its centre and aligned
ALIGNED = {"hole_noise_std": (0.0, 0.0, 0.0), "start_xy_range": 0.0, "start_yaw_range": 0.0}
V_MAX, W_MAX = 0.005, 0.1  # the env's defaults (m/s, rad/s)


def discrete(env: gym.Env) -> DiscretePrimitives:
    while not isinstance(env, DiscretePrimitives):
        env = env.env
    return env


def index_of(wrapper: DiscretePrimitives, kind: PrimitiveType, axis: str, sign: int, speed: float, f_lim: float) -> int:
    matches = [i for i, s in enumerate(wrapper.specs)
               if (s.kind, s.axis, s.sign, s.speed, s.f_lim) == (kind, axis, sign, speed, f_lim)]
    assert len(matches) == 1
    return matches[0]


# --- discrete primitives --------------------------------------------------------------------------------------
def test_exactly_52_distinct_primitives_with_the_listed_parameters():
    env = gym.make("PegSquareDiscrete-v0")
    wrapper = discrete(env)
    assert env.action_space == gym.spaces.Discrete(52)
    forces = (1.0, 2.0, 3.0, math.inf)
    expected = {(PrimitiveType.TRANSLATION, axis, sign, speed, f) for axis in "xy" for sign in (1, -1)
                for speed in (0.4, 1.0) for f in forces}
    expected |= {(PrimitiveType.ROTATION, "z", sign, speed, f) for sign in (1, -1) for speed in (0.4, 1.0) for f in forces}
    expected |= {(PrimitiveType.INSERTION, "z", -1, 1.0, f) for f in forces}
    specs = [(s.kind, s.axis, s.sign, s.speed, s.f_lim) for s in wrapper.specs]
    assert len(specs) == 52 and set(specs) == expected
    assert [s[0] for s in specs].count(PrimitiveType.INSERTION) == 4  # 48 translation and rotation + 4 insertion

    # the primitives the env runs: 52 distinct, with the twists, limits and time-outs the specs say
    prims = wrapper.primitives
    assert len({(p.kind, tuple(p.twist), p.f_lim) for p in prims}) == 52
    for spec, p in zip(wrapper.specs, prims):
        assert p.kind is spec.kind and p.f_lim == spec.f_lim
        expected_twist = np.zeros(6)
        if spec.kind is PrimitiveType.ROTATION:
            expected_twist[3 + "xyz".index(spec.axis)] = spec.sign * spec.speed * W_MAX
            assert p.travel_limit == pytest.approx(math.radians(4.0))
        else:
            expected_twist["xyz".index(spec.axis)] = spec.sign * spec.speed * V_MAX
            assert p.travel_limit == pytest.approx(0.025)
        np.testing.assert_allclose(p.twist, expected_twist, atol=1e-12)
        assert p.timeout == pytest.approx(10.0)  # the env's, as the same primitive has in the hybrid env
    # the documented index order: per direction (+x, -x, +y, -y, +z rot, -z rot), per speed, per force limit
    assert index_of(wrapper, PrimitiveType.TRANSLATION, "x", 1, 0.4, 1.0) == 0
    assert index_of(wrapper, PrimitiveType.TRANSLATION, "x", -1, 0.4, 1.0) == 8
    assert index_of(wrapper, PrimitiveType.TRANSLATION, "y", 1, 1.0, math.inf) == 23
    assert index_of(wrapper, PrimitiveType.ROTATION, "z", 1, 0.4, 1.0) == 32
    assert index_of(wrapper, PrimitiveType.INSERTION, "z", -1, 1.0, 1.0) == 48
    assert str(wrapper.specs[7]) == "translation +x at 1 v_max, f_lim inf N"
    env.close()


def test_other_enumerations_and_bad_arguments():
    assert len(discrete_primitive_specs("xyz", "xyz")) == 100  # both types on all axes: the other reading
    assert len(discrete_primitive_specs(speeds=(0.2, 0.5))) == 52
    for kwargs in ({"translation_axes": "xw"}, {"rotation_axes": "zz"}, {"speeds": (0.0, 1.0)}, {"speeds": (1.5,)},
                   {"force_limits": (-1.0,)}, {"force_limits": ()}):
        with pytest.raises(ValueError):
            discrete_primitive_specs(**kwargs)
    with pytest.raises(TypeError, match="PegInHoleEnv"):
        DiscretePrimitives(gym.make("CartPole-v1"))


def test_bad_discrete_actions():
    env = gym.make("PegSquareDiscrete-v0")
    env.reset(seed=0)
    for bad in (-1, 52, 1.5, True, "3", None):
        with pytest.raises(ValueError):
            env.step(bad)
    env.step(np.int64(51))  # numpy integers and 0-d arrays are fine
    env.step(np.array(3))
    env.close()


@pytest.mark.parametrize("env_id", NEW_IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    checked = discrete(env) if "Discrete" in env_id else env.unwrapped
    with warnings.catch_warnings():
        # the discrete baseline is a wrapper by design
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version.*")
        check_env(checked, skip_render_check=True)
    env.close()


def test_sb3_check_env_accepts_both_baselines():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for env_id in ("PegSquareDiscrete-v0", "PegSquareVelocity-v0"):
        env = gym.make(env_id, max_primitives=2)
        sb3_check_env(env, warn=False, skip_render_check=True)
        env.close()


def test_slow_translations_time_out_as_in_the_hybrid_env():
    env = gym.make("PegSquareDiscrete-v0", **ALIGNED)
    wrapper = discrete(env)
    env.reset(seed=0)
    _, _, _, _, info = env.step(index_of(wrapper, PrimitiveType.TRANSLATION, "x", 1, 0.4, math.inf))
    # 2 mm/s for the env's 10 s: 20 mm, which with the 25 mm of a fast one makes a 5 mm lattice
    assert info["exit_reason"] == "timeout" and info["travel"] == pytest.approx(0.020, rel=0.01)
    _, _, _, _, info = env.step(index_of(wrapper, PrimitiveType.ROTATION, "z", -1, 0.4, math.inf))
    assert info["exit_reason"] == "travel" and info["travel"] == pytest.approx(math.radians(4.0), rel=0.01)
    env.close()


def test_scaled_timeouts_travel_the_full_limit():
    env = gym.make("PegSquareDiscrete-v0", scale_timeout=True, **ALIGNED)
    wrapper = discrete(env)
    assert all(p.timeout == pytest.approx(10.0 / s.speed) for s, p in zip(wrapper.specs, wrapper.primitives))
    env.reset(seed=0)
    _, _, _, _, info = env.step(index_of(wrapper, PrimitiveType.TRANSLATION, "x", 1, 0.4, math.inf))
    # 25 mm at 2 mm/s is 12.5 s, beyond the env's 10 s time-out: the scaled time-out lets it finish
    assert info["exit_reason"] == "travel" and info["travel"] == pytest.approx(0.025, rel=0.01)
    assert info["duration"] > 12.0
    _, _, _, _, info = env.step(index_of(wrapper, PrimitiveType.ROTATION, "z", -1, 0.4, math.inf))
    assert info["exit_reason"] == "travel" and info["travel"] == pytest.approx(math.radians(4.0), rel=0.01)
    env.close()


def test_aligned_discrete_insertions_succeed():
    env = gym.make("PegSquareDiscrete-v0", **ALIGNED)
    insert = index_of(discrete(env), PrimitiveType.INSERTION, "z", -1, 1.0, 3.0)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(insert)  # 25 of the 30 mm down to the hole
    assert info["exit_reason"] == "travel" and not terminated
    _, reward, terminated, _, info = env.step(insert)  # to the bottom, 20 mm deep
    assert info["is_success"] and terminated and reward > 500.0
    env.close()


def test_infinite_force_limit_pushes_on_to_the_safety_stop():
    kwargs = {"start_height": 0.004, "start_xy_range": 0.0, "hole_noise_std": (0.0, 0.0, 0.0), "start_yaw_range": 0.0}
    results = {}
    for f_lim in (1.0, math.inf):
        env = gym.make("PegSquareDiscrete-v0", **kwargs)
        wrapper = discrete(env)
        env.reset(seed=0)
        env.step(index_of(wrapper, PrimitiveType.TRANSLATION, "x", 1, 1.0, math.inf))  # 25 mm aside, above the wall
        _, _, terminated, _, info = env.step(index_of(wrapper, PrimitiveType.INSERTION, "z", -1, 1.0, f_lim))
        results[f_lim] = (info["exit_reason"], terminated)
        env.close()
    assert results[1.0] == ("force", False)  # stops on the surface
    assert results[math.inf] == ("safety", True)  # no force limit: pushes to the 30 N safety force


# --- velocity control -----------------------------------------------------------------------------------------
def test_velocity_time_budget_equals_h_full_speed_primitives():
    env = gym.make("PegSquareVelocity-v0").unwrapped
    assert env.step_duration == pytest.approx(0.3) and env.max_steps == 334  # ceil(20 x 5 s / 0.3 s)
    assert env.max_steps * env.step_duration >= 20 * 0.025 / V_MAX > (env.max_steps - 1) * env.step_duration
    assert gym.make("PegSquareVelocity-v0", max_primitives=10).unwrapped.max_steps == 167
    assert gym.make("PegSquareVelocity-v0", control_periods=5).unwrapped.max_steps == 667
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    assert env.action_parameter_sizes is None  # not a hybrid action

    env = gym.make("PegSquareVelocity-v0", max_steps=3)
    env.reset(seed=0)
    for i in range(3):
        _, _, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
        assert info["exit_reason"] == "held" and info["duration"] == pytest.approx(0.3) and not terminated
        assert truncated == (i == 2) and info["n_primitives"] == i + 1
    env.close()


def test_velocity_is_continuous_and_capped_at_v_max():
    env = gym.make("PegSquareVelocity-v0", **ALIGNED).unwrapped
    obs, _ = env.reset(seed=0)
    start = obs[:3].copy()
    for _ in range(10):
        obs, *_ = env.step(np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32))  # norm sqrt(2), capped to 1
    moved = np.linalg.norm(obs[:3] - start) / 100.0  # cm -> m
    # 3 s at 5 mm/s is 15 mm, less the impedance's lag (no stop between steps); uncapped it would be 21 mm
    assert 0.0145 < moved < 0.0152
    np.testing.assert_allclose(obs[6:8], [0.5 / math.sqrt(2)] * 2, rtol=0.02)  # still moving at v_max, cm/s

    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0], dtype=np.float32))
    assert obs[5] == pytest.approx(math.degrees(3.0 * W_MAX), rel=0.05)  # yaw after 3 s at w_max, deg
    env.close()


def test_velocity_pushing_into_the_surface_ends_on_the_safety_force():
    env = gym.make("PegSquareVelocity-v0", start_height=0.004, **ALIGNED)
    env.reset(seed=0)
    for _ in range(17):  # 25 mm aside, above the wall
        env.step(np.array([1, 0, 0, 0, 0, 0], dtype=np.float32))
    for n in range(1, 40):  # noqa: B007 - n is read after the loop
        _, _, terminated, _, info = env.step(np.array([0, 0, -1, 0, 0, 0], dtype=np.float32))
        if terminated:
            break
    assert info["exit_reason"] == "safety" and info["safety_stop"] and "wrench" in info["detail"]
    # 4 mm to the surface and 15 mm more at 2000 N/m to reach 30 N: about 19 mm at 1.5 mm per step
    assert 10 <= n <= 20 and not info["is_success"]
    env.close()


def test_aligned_velocity_insertion_succeeds():
    env = gym.make("PegSquareVelocity-v0", **ALIGNED)
    env.reset(seed=0)
    for _ in range(40):  # 50 mm down at 1.5 mm per step
        _, reward, terminated, truncated, info = env.step(np.array([0, 0, -1, 0, 0, 0], dtype=np.float32))
        if terminated or truncated:
            break
    assert info["is_success"] and terminated and reward > 500.0
    env.close()


def test_bad_velocity_actions():
    env = gym.make("PegSquareVelocity-v0")
    env.reset(seed=0)
    for bad in (np.zeros(5), np.full(6, np.nan), np.array([np.inf, 0, 0, 0, 0, 0])):
        with pytest.raises(ValueError):
            env.step(bad)
    _, _, _, _, info = env.step(np.full(6, 7.0))  # clipped, then capped
    assert info["exit_reason"] == "held"
    env.close()


# --- training with SB3's own DQN and SAC, and through RL Zoo ---------------------------------------------------
def test_dqn_trains_on_the_discrete_baseline():
    from stable_baselines3 import DQN

    env = gym.make("PegTriangleDiscrete-v0", max_primitives=10)
    model = DQN("MlpPolicy", env, learning_starts=50, batch_size=32, buffer_size=1000, train_freq=1,
                target_update_interval=50, policy_kwargs={"net_arch": [32, 32]}, seed=0)
    model.learn(300)
    assert model.num_timesteps >= 300 and model._n_updates >= 200
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(int(action))
    env.close()


def test_sac_trains_on_the_velocity_baseline():
    from stable_baselines3 import SAC

    env = gym.make("PegPentagonVelocity-v0", max_primitives=2)  # 34-step episodes: several of them in 300 steps
    model = SAC("MlpPolicy", env, learning_starts=50, batch_size=32, buffer_size=1000,
                policy_kwargs={"net_arch": [32, 32]}, seed=0)
    model.learn(300)
    assert model.num_timesteps >= 300 and model._n_updates >= 200
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(action)
    env.close()


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 (the [zoo] extra) is not installed")
@pytest.mark.parametrize(("algo", "env_id"), [("dqn", "PegSquareDiscrete-v0"), ("sac", "PegSquareVelocity-v0")])
def test_rl_zoo_trains_with_our_hyperparams(algo, env_id, tmp_path):
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "-n", "150", "-f", str(tmp_path),
           "--seed", "0", "--eval-freq", "-1", "--num-threads", "1", "-params", "learning_starts:50",
           "--env-kwargs", "max_primitives:2"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert f"hyperparams/{algo}.yml" in out.stdout  # ours, not the zoo's (which has no entry for these ids)
    assert "('gamma', 0.95)" in out.stdout and "('buffer_size', 10000)" in out.stdout
    assert (tmp_path / algo / f"{env_id}_1" / f"{env_id}.zip").is_file()


def test_scale_reward_multiplies_the_reward_only():
    from peg_envs.wrappers import ScaleReward

    plain, scaled = gym.make("PegSquareDiscrete-v0", **ALIGNED), ScaleReward(gym.make("PegSquareDiscrete-v0", **ALIGNED))
    plain.reset(seed=0)
    scaled.reset(seed=0)
    for _ in range(2):
        obs_p, r_p, term_p, _, info_p = plain.step(50)
        obs_s, r_s, term_s, _, info_s = scaled.step(50)
        np.testing.assert_array_equal(obs_p, obs_s)
        assert r_s == pytest.approx(1e-3 * r_p) and term_p == term_s and info_p["is_success"] == info_s["is_success"]
    assert info_s["is_success"]
    with pytest.raises(ValueError):
        ScaleReward(plain, scale=0.0)


def test_potential_shaping_adds_the_telescoping_term_and_nothing_else():
    from peg_envs.wrappers import PotentialShaping

    gamma = 0.9
    plain = gym.make("PegSquareVelocity-v0", max_steps=6)
    shaped = PotentialShaping(gym.make("PegSquareVelocity-v0", max_steps=6), scale=10.0, gamma=gamma)
    obs_p, _ = plain.reset(seed=3)
    obs_s, _ = shaped.reset(seed=3)
    first = shaped.potential(obs_s)
    assert first < -30.0  # the reset is several cm from the goal (module docstring of peg_envs.task)
    rng = np.random.default_rng(0)
    discounted, t, done = 0.0, 0, False
    while not done:
        action = rng.uniform(-1.0, 1.0, 6).astype(np.float32)
        obs_p, r_p, term_p, trunc_p, _ = plain.step(action)
        obs_s, r_s, term_s, trunc_s, info = shaped.step(action)
        np.testing.assert_array_equal(obs_p, obs_s)
        assert (term_p, trunc_p) == (term_s, trunc_s)
        assert r_s == pytest.approx(r_p + info["shaping"], rel=1e-12, abs=1e-12)
        discounted += gamma**t * info["shaping"]
        t += 1
        done = term_s or trunc_s
    # sum_t gamma^t (gamma Phi(s_t+1) - Phi(s_t)) = gamma^T Phi(s_T) - Phi(s_0): the greedy policy is kept
    assert discounted == pytest.approx(gamma**t * shaped.potential(obs_s) - first, rel=1e-9)


def test_potential_shaping_pays_progress_towards_the_nominal_goal():
    from peg_envs.wrappers import PotentialShaping

    env = PotentialShaping(gym.make("PegSquareVelocity-v0", **ALIGNED), scale=10.0, gamma=1.0)
    env.reset(seed=0)
    down = [env.step(np.array([0, 0, -1, 0, 0, 0], dtype=np.float32))[4]["shaping"] for _ in range(3)]
    up = env.step(np.array([0, 0, 1, 0, 0, 0], dtype=np.float32))[4]["shaping"]
    # a full-speed step lasts 0.3 s at 0.5 cm/s: 0.15 cm, so about 1.5 once the impedance has caught up
    assert all(s > 0.5 for s in down[1:]) and max(down) < 1.6
    assert up < 0.0


@pytest.mark.parametrize("kwargs", [{"scale": 0.0}, {"scale": float("nan")}, {"gamma": 0.0}, {"gamma": 1.5}])
def test_potential_shaping_refuses_bad_keywords(kwargs):
    from peg_envs.wrappers import PotentialShaping

    with pytest.raises(ValueError, match=next(iter(kwargs))):
        PotentialShaping(gym.make("PegSquareVelocity-v0"), **kwargs)


def test_potential_shaping_refuses_an_env_without_a_peg_task():
    from peg_envs.wrappers import PotentialShaping

    with pytest.raises(ValueError, match="needs a peg env"):
        PotentialShaping(gym.make("CartPole-v1"))


def test_velocity_rotation_axes_keeps_only_the_named_angular_components():
    env = gym.make("PegSquareVelocity-v0", rotation_axes="z", **ALIGNED)
    assert env.action_space.shape == (4,)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32))
    # wz = w_max for 0.3 s turns the peg about 0.03 rad (1.7 deg) in yaw and leaves it upright
    assert 1.0 < obs[5] < 1.8 and abs(obs[3]) < 0.05 and abs(obs[4]) < 0.05
    with pytest.raises(ValueError, match="rotation_axes='z'"):
        env.step(np.zeros(6, dtype=np.float32))
    for bad in ("zx", "w", "xyzz"):
        with pytest.raises(ValueError, match="rotation_axes"):
            gym.make("PegSquareVelocity-v0", rotation_axes=bad)
