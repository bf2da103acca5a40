import numpy as np
import pytest
from gymnasium import spaces

from sb3_hybrid.common.envs import HybridBanditEnv
from sb3_hybrid.common.spaces import (
    HybridActionSpaceError,
    check_hybrid_action,
    declared_parameter_sizes,
    hybrid_action_layout,
)


def hybrid(k: int, p: int, low: float = -1.0, high: float = 1.0) -> spaces.Tuple:
    return spaces.Tuple((spaces.Discrete(k), spaces.Box(low, high, (p,), dtype=np.float32)))


def test_declared_layout_gives_slices_and_mask():
    layout = hybrid_action_layout(hybrid(3, 9), (4, 4, 1))
    assert layout.offsets == (0, 4, 8, 9)
    assert layout.parameter_slice(2) == slice(8, 9)
    mask = layout.parameter_mask()
    assert mask.shape == (3, 9)
    np.testing.assert_array_equal(mask.sum(axis=1), [4, 4, 1])
    np.testing.assert_array_equal(mask.sum(axis=0), np.ones(9))


def test_an_action_may_own_no_parameters():
    layout = hybrid_action_layout(hybrid(3, 3), (1, 2, 0))
    assert layout.parameter_slice(2) == slice(3, 3)
    assert layout.parameter_mask()[2].sum() == 0


def test_equal_split_is_inferred_only_when_divisible():
    assert hybrid_action_layout(hybrid(3, 6)).parameter_sizes == (2, 2, 2)
    with pytest.raises(HybridActionSpaceError, match="action_parameter_sizes"):
        hybrid_action_layout(hybrid(3, 7))


@pytest.mark.parametrize(
    "space, message",
    [
        (spaces.Box(-1, 1, (3,)), "Tuple"),
        (spaces.Discrete(3), "Tuple"),
        (spaces.Tuple((spaces.Discrete(2),)), "exactly 2"),
        (spaces.Tuple((spaces.MultiDiscrete([2, 2]), spaces.Box(-1, 1, (2,)))), "MultiDiscrete"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Tuple((spaces.Box(-1, 1, (2,)),)))), "Nested"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Box(-np.inf, np.inf, (2,)))), "finite"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Box(-1, 1, (2, 2)))), "one-dimensional"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Discrete(3))), "Box"),
        (spaces.Tuple((spaces.Discrete(2, start=1), spaces.Box(-1, 1, (2,)))), "start at 0"),
    ],
)
def test_non_hybrid_spaces_are_refused_with_the_reason(space, message):
    with pytest.raises(HybridActionSpaceError, match=message):
        hybrid_action_layout(space)


@pytest.mark.parametrize(
    "sizes, message", [((4, 4), "one size per"), ((4, 4, 2), "adds up to 10"), ((5, 5, -1), "non-negative")]
)
def test_layouts_that_do_not_add_up_are_refused(sizes, message):
    with pytest.raises(HybridActionSpaceError, match=message):
        hybrid_action_layout(hybrid(3, 9), sizes)


def test_scaling_round_trips_and_maps_bounds():
    space = spaces.Tuple((spaces.Discrete(2), spaces.Box(np.array([0.0, -5.0]), np.array([5.0, 5.0]), dtype=np.float32)))
    layout = hybrid_action_layout(space)
    np.testing.assert_allclose(layout.scale(np.array([0.0, -5.0])), [-1.0, -1.0])
    np.testing.assert_allclose(layout.scale(np.array([5.0, 5.0])), [1.0, 1.0])
    np.testing.assert_allclose(layout.scale(np.array([2.5, 0.0])), [0.0, 0.0])
    x = np.random.default_rng(0).uniform(space[1].low, space[1].high, size=(10, 2))
    np.testing.assert_allclose(layout.unscale(layout.scale(x)), x, rtol=1e-6, atol=1e-6)


def test_env_declared_layout_is_read_through_wrappers_and_vecenvs():
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    wrapped = gym.wrappers.TimeLimit(HybridBanditEnv(), 5)
    assert declared_parameter_sizes(wrapped) == (1, 2, 0)
    assert declared_parameter_sizes(DummyVecEnv([HybridBanditEnv, HybridBanditEnv])) == (1, 2, 0)
    assert declared_parameter_sizes(gym.make("CartPole-v1")) is None


@pytest.mark.parametrize(
    "action, message",
    [
        (3, "pair"),
        ((0, np.zeros(3), 1), "pair"),
        ((1.5, np.zeros(3)), "integer"),
        ((3, np.zeros(3)), "outside"),
        ((0, np.zeros(4)), "shape"),
        ((0, np.array([0.0, np.nan, 0.0])), "finite"),
    ],
)
def test_bad_actions_are_named(action, message):
    layout = hybrid_action_layout(hybrid(3, 3))
    with pytest.raises(HybridActionSpaceError, match=message):
        check_hybrid_action(action, layout)
