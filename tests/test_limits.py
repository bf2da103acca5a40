"""peg_envs.robots.limits: the one per-period check (the controller's and the safety layer's) and the one
non_finite_fields."""

import math

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

import peg_envs.controller
import peg_envs.real
import peg_envs.robots.protocol
import peg_envs.robots.safety
import peg_envs.robots.server
from peg_envs.controller import PrimitiveController, Workspace
from peg_envs.robots.base import ToolState
from peg_envs.robots.limits import Limits, non_finite_fields, within_limits
from peg_envs.robots.safety import SafetyRobot


def _state(rng, scale=1.0):
    q = rng.normal(size=4)
    q[0] = abs(q[0]) + 2.0  # mostly upright
    q /= np.linalg.norm(q)
    return ToolState.from_arrays(rng.normal(0, 0.05 * scale, 3), q, rng.normal(0, 0.05 * scale, 3),
                                 rng.normal(0, 0.5 * scale, 3), rng.normal(0, 20 * scale, 3), rng.normal(0, 2 * scale, 3),
                                 1.0)


def test_every_module_uses_the_one_non_finite_fields():
    for module in (peg_envs.controller, peg_envs.real, peg_envs.robots.safety, peg_envs.robots.server):
        assert module.non_finite_fields is non_finite_fields
    assert not hasattr(peg_envs.robots.protocol, "non_finite_fields")


def test_non_finite_fields_names_the_fields_and_optionally_the_extras():
    state = ToolState(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3), np.array([0, math.nan, 0]),
                      np.zeros(3), math.inf, extras={"current": [1.0, math.nan], "name": "ur5"})
    assert non_finite_fields(state) == ["force", "time"]
    assert non_finite_fields(state, extras=True) == ["force", "time", "extras['current']"]
    assert non_finite_fields(ToolState.from_floats((0.0,) * 3 + (1.0,) + (0.0,) * 16)) == []


def test_the_controller_and_the_safety_layer_agree_with_within_limits():
    rng = np.random.default_rng(0)
    box = Workspace(np.array([-0.06, -0.06, -0.04]), np.array([0.06, 0.06, 0.06]), max_tilt=0.35)
    controller = PrimitiveController(KinematicRobot(), box, safety_force=30.0, safety_torque=3.0)
    safe = SafetyRobot(KinematicRobot(), workspace_low=box.low, workspace_high=box.high, max_force=30.0, max_torque=3.0)
    safety_limits = Limits(30.0, 3.0, box.low, box.high, max_speed=2.0 * safe.max_linear_speed,
                           max_angular_speed=2.0 * safe.max_angular_speed).floats()
    outcomes = set()
    for i in range(2000):
        state = _state(rng, scale=1.0 + i / 500)
        ok = within_limits(state.floats(), controller.limits())
        assert ok == (controller.safety_violation(state) == "")
        ok_safe = within_limits(state.floats(), safety_limits)
        assert ok_safe == (safe._violation(state) is None)
        outcomes |= {ok, ok_safe}
    assert outcomes == {True, False}


@pytest.mark.parametrize("index", range(20))
def test_a_non_finite_float_anywhere_fails_the_check(index):
    values = [0.0] * 20
    values[3] = 1.0
    assert within_limits(values, Limits().floats())
    values[index] = math.nan
    assert not within_limits(values, Limits().floats())
