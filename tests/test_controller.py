"""PrimitiveController on the kinematic robot: every exit reason, with the travel and duration it reports."""

import dataclasses
import math
import pickle

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.controller import NON_FINITE, PrimitiveController, Workspace
from peg_envs.primitives import Primitive, PrimitiveType
from peg_envs.robots.base import RobotFault, ToolState
from peg_envs.rotations import quat_mul, rotvec_to_quat

PERIOD = 0.01  # s
SPEED = 0.005  # m/s


def translation(direction, f_lim=math.inf, travel_limit=0.025, timeout=10.0, speed=SPEED):
    twist = np.zeros(6)
    twist[:3] = np.asarray(direction, dtype=float) * speed
    return Primitive(PrimitiveType.TRANSLATION, twist, f_lim, travel_limit, timeout)


class RotatingRobot(KinematicRobot):
    """The kinematic robot that also integrates its angular velocity (the base robot keeps its orientation)."""

    def command_twist(self, twist):
        super().command_twist(twist)
        self.quaternion = quat_mul(rotvec_to_quat(np.asarray(twist[3:], dtype=float) * self.control_period), self.quaternion)
        return self.read_state()


class FaultAfter(KinematicRobot):
    """Raises RobotFault on the ``n``-th command, as a real arm's protective stop does."""

    def __init__(self, n, **kwargs):
        super().__init__(**kwargs)
        self.n = n

    def command_twist(self, twist):
        if self.commands + 1 >= self.n:
            raise RobotFault("protective stop")
        return super().command_twist(twist)


def test_no_motion_runs_nothing():
    robot = KinematicRobot(control_period=PERIOD)
    result = PrimitiveController(robot).run(translation([0.0, 0.0, 0.0]))
    assert (result.exit_reason, result.travel, result.duration, result.steps) == ("no_motion", 0.0, 0.0, 0)
    assert robot.commands == 0


def test_free_translation_ends_on_travel_at_the_limit():
    robot = KinematicRobot(control_period=PERIOD)
    result = PrimitiveController(robot).run(translation([1.0, 0.0, 0.0], travel_limit=0.025))
    assert result.exit_reason == "travel"
    # the controller slows down before the limit instead of overshooting it
    assert 0.025 * (1 - 1e-3) <= result.travel <= 0.025
    assert result.travel == pytest.approx(np.linalg.norm(result.state.position - [0.0, 0.0, 0.03]))
    # at full speed the 25 mm take 5 s, and the slow-down a few periods more
    assert 5.0 - 1e-9 <= result.duration <= 5.0 + 20 * PERIOD
    assert result.duration == pytest.approx(result.steps * PERIOD)
    assert robot.stops == 1 and not np.any(robot.twist)


def test_free_rotation_ends_on_travel_at_four_degrees():
    robot = RotatingRobot(control_period=PERIOD)
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])
    limit = math.radians(4.0)
    result = PrimitiveController(robot).run(Primitive(PrimitiveType.ROTATION, twist, math.inf, limit, 10.0))
    assert result.exit_reason == "travel"
    assert limit * (1 - 1e-3) <= result.travel <= limit + 1e-12
    assert result.duration == pytest.approx(result.steps * PERIOD)
    assert result.duration >= limit / 0.1


def test_contact_ends_on_force_past_f_lim():
    robot = KinematicRobot(control_period=PERIOD, floor_z=0.0, stiffness=2000.0)
    result = PrimitiveController(robot).run(translation([0.0, 0.0, -1.0], f_lim=2.0, travel_limit=0.05))
    assert result.exit_reason == "force"
    assert result.state.force[2] > 2.0
    # 2 N at 2000 N/m is 1 mm into the floor, overshot by at most one period of motion
    assert 0.030 + 0.001 <= result.travel <= 0.030 + 0.001 + SPEED * PERIOD + 1e-12
    assert result.duration == pytest.approx(result.travel / SPEED)


def test_force_along_another_axis_does_not_end_a_translation():
    robot = KinematicRobot([0.0, 0.0, -0.002], control_period=PERIOD)  # pressed 4 N into the floor
    result = PrimitiveController(robot).run(translation([1.0, 0.0, 0.0], f_lim=1.0, travel_limit=0.01))
    assert result.exit_reason == "travel"


def test_timeout_ends_a_slow_primitive():
    robot = KinematicRobot(control_period=PERIOD)
    result = PrimitiveController(robot).run(translation([0.0, 1.0, 0.0], travel_limit=0.025, timeout=1.0))
    assert result.exit_reason == "timeout"
    assert result.duration == pytest.approx(1.0)
    assert result.travel == pytest.approx(SPEED * 1.0)


def test_safety_force_ends_any_primitive():
    robot = KinematicRobot(control_period=PERIOD)
    controller = PrimitiveController(robot, safety_force=1.0)
    result = controller.run(translation([0.0, 0.0, -1.0], f_lim=5.0, travel_limit=0.05))
    assert result.exit_reason == "safety"
    assert "safety limits" in result.detail
    assert result.state.force[2] > 1.0


def test_leaving_the_workspace_is_a_safety_stop():
    robot = KinematicRobot(control_period=PERIOD)
    box = Workspace(np.array([-0.01, -0.01, 0.0]), np.array([0.01, 0.01, 0.05]))
    result = PrimitiveController(robot, box).run(translation([1.0, 0.0, 0.0]))
    assert result.exit_reason == "safety"
    assert "left the workspace" in result.detail
    assert result.travel == pytest.approx(0.01, abs=SPEED * PERIOD)


def test_robot_fault_ends_the_primitive_with_its_message():
    robot = FaultAfter(5, control_period=PERIOD)
    result = PrimitiveController(robot).run(translation([1.0, 0.0, 0.0]))
    assert (result.exit_reason, result.detail, result.steps) == ("fault", "protective stop", 4)
    assert result.duration == pytest.approx(4 * PERIOD)


def test_non_finite_reading_is_a_fault():
    class NanForce(KinematicRobot):
        def read_state(self):
            state = super().read_state()
            force = np.array([0.0, 0.0, math.nan]) if self.commands >= 3 else state.force
            return ToolState(state.position, state.quaternion, state.linear_velocity, state.angular_velocity, force,
                             state.torque, state.time)

    result = PrimitiveController(NanForce(control_period=PERIOD)).run(translation([1.0, 0.0, 0.0], f_lim=1.0))
    assert result.exit_reason == "fault"
    assert result.detail.startswith(NON_FINITE)


def test_hold_runs_its_periods_without_a_stop():
    robot = KinematicRobot(control_period=PERIOD)
    result = PrimitiveController(robot).hold(np.array([SPEED, 0.0, 0.0, 0.0, 0.0, 0.0]), 10)
    assert (result.exit_reason, result.steps) == ("held", 10)
    assert result.duration == pytest.approx(10 * PERIOD)
    assert result.travel == pytest.approx(10 * PERIOD * SPEED)
    assert robot.stops == 0  # consecutive holds make one motion


def test_hold_stops_on_a_safety_violation():
    robot = KinematicRobot(control_period=PERIOD)
    result = PrimitiveController(robot, safety_force=1.0).hold(np.array([0.0, 0.0, -0.5, 0.0, 0.0, 0.0]), 100)
    assert result.exit_reason == "safety" and result.steps < 100
    assert robot.stops == 1


def test_a_tool_state_made_from_floats_is_the_state_of_those_floats():
    values = tuple(float(v) for v in range(1, 21))
    state = ToolState.from_floats(values)
    plain = ToolState(np.array(values[0:3]), np.array(values[3:7]), np.array(values[7:10]), np.array(values[10:13]),
                      np.array(values[13:16]), np.array(values[16:19]), values[19])
    assert state.floats() == plain.floats() == values
    for name in ("position", "quaternion", "linear_velocity", "angular_velocity", "force", "torque"):
        np.testing.assert_array_equal(getattr(state, name), getattr(plain, name))
        assert getattr(state, name).dtype == np.float64
    assert state.time == 20.0 and state.extras == {}
    np.testing.assert_array_equal(state.wrench, np.arange(14.0, 20.0))
    with pytest.raises(AttributeError):
        state.position = np.zeros(3)  # frozen, as the dataclass
    with pytest.raises(AttributeError, match="no attribute 'velocity'"):
        _ = state.velocity
    # a copy with a field replaced reads the new value through floats() too
    moved = dataclasses.replace(state, position=np.array([7.0, 8.0, 9.0]))
    assert moved.floats()[:4] == (7.0, 8.0, 9.0, 4.0)
    restored = pickle.loads(pickle.dumps(state))
    assert restored.floats() == values
    np.testing.assert_array_equal(restored.torque, [17.0, 18.0, 19.0])
    with pytest.raises(ValueError, match="20 floats, got 19"):
        ToolState.from_floats(values[:-1])
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.extra_field = 1


def test_a_float_state_edited_in_place_reads_as_edited():
    """A wrapper that edits the arrays of the state it hands on (taring the force, say) is what the checks see."""
    state = ToolState.from_floats(tuple(float(v) for v in range(1, 21)))
    state.force[2] = math.nan
    assert math.isnan(state.floats()[15])
    object.__setattr__(state, "time", 99.0)
    assert state.floats()[-1] == 99.0
