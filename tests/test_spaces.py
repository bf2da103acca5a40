import numpy as np
import pytest
from gymnasium import spaces

from sb3_hybrid.common.envs import HybridBanditEnv
from sb3_hybrid.common.spaces import (
    HybridActionSpaceError,
    check_hybrid_action,
    declared_parameter_sizes,
    hybrid_action_form,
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
        (spaces.Tuple((spaces.Discrete(2),)), "at least 2"),
        (spaces.Tuple((spaces.MultiDiscrete([2, 2]), spaces.Box(-1, 1, (2,)))), "MultiDiscrete"),
        (spaces.Tuple((spaces.Tuple((spaces.Discrete(2),)), spaces.Box(-1, 1, (2,)))), "Nested.*first element"),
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


def box(low: float, high: float, n: int, dtype: type = np.float32) -> spaces.Box:
    return spaces.Box(low, high, (n,), dtype=dtype)


NESTED = spaces.Tuple((spaces.Discrete(3), spaces.Tuple((box(0, 2, 1), box(-1, 1, 2, np.float64), box(-1, 1, 0)))))
PER_ACTION = spaces.Tuple((spaces.Discrete(3), box(0, 2, 1), box(-1, 1, 2, np.float64)))  # action 2's Box left out


@pytest.mark.parametrize("space, form", [(NESTED, "nested"), (PER_ACTION, "per_action"), (hybrid(3, 3), "flat")])
def test_each_form_gives_the_flat_layout_with_each_box_bounds(space, form):
    action_form = hybrid_action_form(space, (1, 2, 0) if form == "flat" else None)
    assert action_form.form == form
    layout = action_form.layout
    assert layout.parameter_sizes == (1, 2, 0) and layout.n_parameters == 3
    if form != "flat":
        np.testing.assert_array_equal(layout.low, [0, -1, -1])
        np.testing.assert_array_equal(layout.high, [2, 1, 1])
        assert hybrid_action_layout(space).parameter_sizes == (1, 2, 0)


@pytest.mark.parametrize("space", [NESTED, PER_ACTION])
def test_env_form_round_trips_with_each_box_shape_and_dtype(space):
    action_form = hybrid_action_form(space)
    space.seed(0)
    for _ in range(20):
        action = space.sample()
        k, x = action_form.to_flat(action)
        assert x.dtype == np.float32 and x.shape == (3,)
        back = action_form.to_env(k, x)
        assert space.contains(back), back
        parts = back[1] if action_form.form == "nested" else back[1:]
        assert [p.dtype for p in parts] == [b.dtype for b in action_form.boxes]
        assert [p.shape for p in parts] == [b.shape for b in action_form.boxes]
        np.testing.assert_allclose(np.concatenate(parts), x, rtol=1e-6)
    assert len(action_form.to_env(2, np.zeros(3, np.float32))) == (2 if action_form.form == "nested" else 3)


def test_to_env_stays_inside_a_float64_box_whose_bound_float32_rounds_outside():
    space = spaces.Tuple((spaces.Discrete(2), box(0.0, 0.1, 1, np.float64), box(0.0, 0.1, 1, np.float64)))
    action_form = hybrid_action_form(space)
    high32 = action_form.layout.high  # float32(0.1) > 0.1
    assert float(high32[0]) > 0.1
    assert space.contains(action_form.to_env(0, high32.copy()))


@pytest.mark.parametrize(
    "space, message",
    [
        (spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(-1, 1, 2),)))), "one Box per discrete action.*2.*but 1"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(-1, 1, 1),) * 3))), "one Box per discrete action.*2.*but 3"),
        (
            spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(-1, 1, 1), spaces.Box(-1, 1, (2, 2)))))),
            "Box of action 1 must be one-dimensional",
        ),
        (spaces.Tuple((spaces.Discrete(2), box(-1, 1, 1), spaces.Box(-1, 1, (2, 2)))), "Box of action 1 must be one-dim"),
        (
            spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(-np.inf, 1, 1), box(-1, 1, 1))))),
            "Box of action 0 must have finite bounds",
        ),
        (spaces.Tuple((spaces.Discrete(2), box(-1, 1, 1), box(-1, np.inf, 1))), "Box of action 1 must have finite bounds"),
        (spaces.Tuple((spaces.MultiDiscrete([2, 2]), spaces.Tuple((box(-1, 1, 1),) * 2))), "MultiDiscrete"),
        (spaces.Tuple((spaces.MultiDiscrete([2, 2]), box(-1, 1, 1), box(-1, 1, 1))), "MultiDiscrete"),
        (spaces.Tuple((spaces.Discrete(2), box(-1, 1, 1), box(-1, 1, 1), box(-1, 1, 1))), "at most one Box per discrete"),
        (
            spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(-1, 1, 1), spaces.Tuple((box(-1, 1, 1),)))))),
            "Nested Tuple spaces are not supported as the parameters of action 1",
        ),
        (spaces.Tuple((spaces.Discrete(2), box(-1, 1, 1), spaces.Discrete(2))), "parameters of action 1 must be a Box"),
        (spaces.Tuple((spaces.Discrete(2), box(-1, 1, 1), box(0, 5, 1, np.int64))), "action 1 must have a floating-point"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Tuple((box(1, 1, 1), box(-1, 1, 1))))), "action 0 needs high > low"),
    ],
)
def test_unsupported_per_action_spaces_are_refused_with_the_reason(space, message):
    with pytest.raises(HybridActionSpaceError, match=message):
        hybrid_action_form(space)


def test_a_layout_that_disagrees_with_the_per_action_boxes_is_refused():
    with pytest.raises(HybridActionSpaceError, match="disagrees"):
        hybrid_action_form(NESTED, (1, 1, 1))
    assert hybrid_action_form(NESTED, (1, 2, 0)).layout.parameter_sizes == (1, 2, 0)


@pytest.mark.parametrize(
    "space, action, message",
    [
        (NESTED, (0, np.zeros(1), np.zeros(2)), r"\(k, \(x_0"),
        (NESTED, (0, (np.zeros(1), np.zeros(2))), "holds 3 parameter arrays, got 2"),
        (NESTED, (0, (np.zeros(1), np.zeros(3), np.zeros(0))), "action 1 must have shape \\(2,\\)"),
        (NESTED, (3, (np.zeros(1), np.zeros(2), np.zeros(0))), "outside"),
        (PER_ACTION, (0, (np.zeros(1), np.zeros(2))), r"\(k, x_0, \.\.\., x_1\)"),
        (PER_ACTION, (0, np.zeros(1), np.array([0.0, np.nan])), "finite"),
    ],
)
def test_bad_actions_in_a_per_action_form_are_named(space, action, message):
    with pytest.raises(HybridActionSpaceError, match=message):
        hybrid_action_form(space).to_flat(action)
