"""peg_envs.task: observation, reset draw, reward, success and outcome, on hand-made states."""

import math

import numpy as np
import pytest

from peg_envs.controller import PrimitiveResult
from peg_envs.robots.base import ToolState
from peg_envs.rotations import yaw_quat
from peg_envs.task import HolePose, PegTask, StepOutcome

TASK = PegTask()
NOMINAL = HolePose(np.array([0.4, -0.1, 0.02]), math.radians(30.0))


def state(position, yaw=0.0, velocity=(0.0, 0.0, 0.0), force=(0.0, 0.0, 0.0)):
    return ToolState(np.asarray(position, dtype=float), yaw_quat(yaw), np.asarray(velocity, dtype=float), np.zeros(3),
                     np.asarray(force, dtype=float), np.zeros(3), 0.0)


def result(s, reason="force"):
    return PrimitiveResult(reason, 0.01, 1.0, 10, s)


def test_observation_is_in_the_nominal_hole_frame_in_cm_and_deg():
    # 1 cm along the hole's own x axis, turned 5 degrees further than the hole, moving 1 cm/s along that axis
    axis = np.array([math.cos(NOMINAL.yaw), math.sin(NOMINAL.yaw), 0.0])
    obs = TASK.observation(state(NOMINAL.position + 0.01 * axis, NOMINAL.yaw + math.radians(5.0), 0.01 * axis,
                                 force=(0.0, 0.0, 3.0)), NOMINAL)
    assert obs.dtype == np.float32 and obs.shape == (18,)
    np.testing.assert_allclose(obs[0:3], [1.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(obs[3:6], [0.0, 0.0, 5.0], atol=1e-4)
    np.testing.assert_allclose(obs[6:9], [1.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(obs[12:15], [0.0, 0.0, 3.0], atol=1e-5)
    assert TASK.observation_space().contains(obs)


def test_observation_clips_spikes_and_zeroes_nan():
    level = HolePose(NOMINAL.position, 0.0)
    obs = TASK.observation(state(level.position, force=(1e6, 0.0, -1e6)), level)
    np.testing.assert_array_equal(obs[12:15], [50.0, 0.0, -50.0])
    # the frame rotation spreads a NaN over the vector; the observation must stay finite
    obs = TASK.observation(state(level.position, force=(1.0, math.nan, 0.0)), level)
    assert np.all(np.isfinite(obs))


def test_reset_draw_is_seeded_and_in_range():
    a = TASK.sample_episode(np.random.default_rng(5), NOMINAL)
    b = TASK.sample_episode(np.random.default_rng(5), NOMINAL)
    np.testing.assert_array_equal(a.position, b.position)
    assert a.noise_seed == b.noise_seed and a.hole == a.hole
    rel = a.position - NOMINAL.position
    assert rel[2] == pytest.approx(TASK.start_height)
    assert np.all(np.abs(rel[:2]) <= TASK.start_xy_range * math.sqrt(2))
    for seed in range(20):
        start = TASK.sample_episode(np.random.default_rng(seed), NOMINAL)
        assert abs(start.hole.yaw - NOMINAL.yaw) < 6 * TASK.hole_noise_std[2]
        assert start.hole.position[2] == NOMINAL.position[2]  # holes are level: no noise in z


def test_reward_is_ten_to_three_minus_the_distance_in_cm():
    goal = TASK.goal_position(NOMINAL)
    assert TASK.reward(state(goal), NOMINAL) == pytest.approx(1000.0)
    assert TASK.reward(state(goal + np.array([0.0, 0.0, 0.01])), NOMINAL) == pytest.approx(100.0)
    assert TASK.distance(state(goal + np.array([0.03, 0.04, 0.0])), NOMINAL) == pytest.approx(5.0)


def test_success_needs_depth_and_radius():
    goal = TASK.goal_position(NOMINAL)
    assert TASK.is_success(state(goal + np.array([0.0, 0.0, TASK.success_tolerance * 0.9])), NOMINAL)
    assert not TASK.is_success(state(goal + np.array([0.0, 0.0, TASK.success_tolerance * 1.1])), NOMINAL)
    assert not TASK.is_success(state(goal + np.array([TASK.success_radius * 1.1, 0.0, 0.0])), NOMINAL)


def test_outcome_reward_to_go_fault_and_safety():
    goal = state(TASK.goal_position(NOMINAL))
    assert TASK.outcome(result(goal), NOMINAL, steps_left=4) == StepOutcome(True, pytest.approx(5000.0))
    assert PegTask(success_reward_to_go=False).outcome(result(goal), NOMINAL, steps_left=4).reward == pytest.approx(1000.0)
    assert TASK.outcome(result(goal), NOMINAL, lambda s: False, steps_left=4).reward == pytest.approx(1000.0)
    # discounted: the goal reward for this step and each of the 2 left, times 0.5 per step
    assert PegTask(reward_to_go_discount=0.5).outcome(result(goal), NOMINAL, steps_left=2).reward == pytest.approx(1750.0)
    fault = TASK.outcome(result(goal, "fault"), NOMINAL, steps_left=4)
    assert fault == StepOutcome(fault=True) and fault.reward == 0.0 and fault.terminated
    away = state(NOMINAL.position + np.array([0.0, 0.0, 0.03]))
    safety = TASK.outcome(result(away, "safety"), NOMINAL)
    assert safety.safety and safety.terminated and not safety.success
    assert not TASK.outcome(result(away, "travel"), NOMINAL).terminated


def test_info_at_reset_and_after_a_primitive():
    assert StepOutcome().info(None, "none", 0) == {
        "is_success": False, "exit_reason": "reset", "primitive": "none", "travel": 0.0, "duration": 0.0,
        "safety_stop": False, "detail": "", "n_primitives": 0,
    }
    info = StepOutcome(safety=True).info(result(state(NOMINAL.position), "safety"), "translation", 3)
    assert (info["exit_reason"], info["travel"], info["duration"], info["safety_stop"]) == ("safety", 0.01, 1.0, True)


def test_workspace_is_a_box_around_the_nominal_hole():
    workspace = TASK.workspace(NOMINAL)
    np.testing.assert_allclose(workspace.low, NOMINAL.position - np.array([0.06, 0.06, 0.04]))
    np.testing.assert_allclose(workspace.high, NOMINAL.position + np.array([0.06, 0.06, 0.06]))
    assert workspace.max_tilt == TASK.max_tilt


@pytest.mark.parametrize("name", ["safety_force", "safety_torque", "goal_depth", "start_xy_range", "max_tilt"])
def test_task_refuses_bad_constants(name):
    with pytest.raises(ValueError, match=name):
        PegTask(**{name: -1.0})


@pytest.mark.parametrize("discount", [0.0, -0.5, 1.5, float("nan")])
def test_reward_to_go_discount_outside_0_1_is_refused(discount):
    with pytest.raises(ValueError, match="reward_to_go_discount"):
        PegTask(reward_to_go_discount=discount)
