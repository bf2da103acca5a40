"""DomainRandomization: per-episode gap draws, repeat per seed, no change without ranges, clear errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import peg_envs  # noqa: F401
from peg_envs.wrappers import DomainRandomization

RANGES = {"friction_scale": (0.8, 1.6), "latency": (0, 2), "force_noise": (0.0, 0.2), "peg_mass_scale": (1.0, 2.0)}
ACTIONS = [(0, np.array([0.3, -0.2, -1.0, 2.0, 0, 0, 0, 0, 0], np.float32)), (2, np.full(9, 3.0, np.float32)),
           (1, np.array([0, 0, 0, 0, 0, 0, 1.0, 2.0, 0], np.float32))]


def rollout(env: gym.Env, seed: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for action in ACTIONS:
        obs, reward, *_ = env.step(action)
        out += [obs, np.array([reward])]
    return out


def test_draws_differ_per_episode_and_repeat_per_seed() -> None:
    env = DomainRandomization(gym.make("PegSquare-v0"), RANGES)
    draws = [env.reset(seed=3)[1]["gap"], env.reset()[1]["gap"], env.reset()[1]["gap"]]
    assert draws[0] != draws[1] != draws[2]
    assert env.reset(seed=3)[1]["gap"] == draws[0]
    assert all(RANGES[k][0] <= v <= RANGES[k][1] for d in draws for k, v in d.items())
    # the draw reaches the physics: the robot's model has the drawn friction
    friction = env.unwrapped.robot.model.geom_friction[:, 0].max()
    assert friction == pytest.approx(0.3 * draws[0]["friction_scale"])
    a, b = rollout(env, 5), rollout(env, 5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    env.close()


@pytest.mark.parametrize("ranges", [None, {}])
def test_no_ranges_is_the_plain_env_bit_for_bit(ranges: dict | None) -> None:
    plain, wrapped = gym.make("PegSquare-v0"), DomainRandomization(gym.make("PegSquare-v0"), ranges)
    for seed in (0, 1):
        assert all(np.array_equal(x, y) for x, y in zip(rollout(plain, seed), rollout(wrapped, seed), strict=True))


@pytest.mark.parametrize(("ranges", "match"), [
    ({"frictoin_scale": (1, 2)}, "frictoin_scale"), ({"friction_scale": (2, 1)}, "friction_scale"),
    ({"jitter": (0, 3)}, "jitter"), ({"latency": (0.2, 0.8)}, "latency"), ({"hole_bias": (0, 1)}, "hole_bias"),
    ({"twist_lag": "fast"}, "twist_lag"),
])
def test_bad_ranges_are_named(ranges: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DomainRandomization(gym.make("PegSquare-v0"), ranges)


def test_velocity_and_discrete_envs_take_it() -> None:
    for env_id in ("PegSquareVelocity-v0", "PegSquareDiscrete-v0"):
        env = DomainRandomization(gym.make(env_id), {"friction_scale": (1.0, 2.0)})
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()


def test_the_dr_hyperparams_file_is_tsmpdqn_yml_plus_the_wrapper() -> None:
    from pathlib import Path

    import yaml
    from rl_zoo3.utils import get_wrapper_class

    root = Path(__file__).resolve().parent.parent / "hyperparams"
    plain = yaml.safe_load((root / "tsmpdqn.yml").read_text())["PegSquare-v0"]
    dr = yaml.safe_load((root / "tsmpdqn_dr.yml").read_text())["PegSquare-v0"]
    wrapper = dr.pop("env_wrapper")
    assert dr == plain
    env = get_wrapper_class({"env_wrapper": wrapper})(gym.make("PegSquare-v0"))
    assert isinstance(env, DomainRandomization) and env.gap_ranges["latency"] == (0.0, 2.0)
    env.reset(seed=0)
    env.close()
