"""The simulated robot's fast path: the controller reads its state as floats (``command_twist_floats``), and a
twist repeated over periods is written to the actuators once. Both must leave every trajectory as it was."""

import math

import numpy as np
import pytest

from peg_envs.controller import PrimitiveController
from peg_envs.primitives import make_primitive
from peg_envs.robots.base import Robot, ToolState
from peg_envs.robots.mujoco_robot import make_sim_robot
from peg_envs.task import HolePose, PegTask

START = np.array([0.002, -0.001, 0.006])  # m, above the hole's top surface
DOWN = np.array([0.0, 0.0, -0.005, 0.0, 0.0, 0.0])  # m/s


class PassThrough(Robot):
    """A robot that hands every call on: a Robot without ``command_twist_floats``, so the controller takes the
    path every other robot takes (a ToolState a period)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.control_period = robot.control_period
        self.commands = 0

    def read_state(self) -> ToolState:
        return self.robot.read_state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self.commands += 1
        return self.robot.command_twist(twist)

    def stop(self) -> ToolState:
        return self.robot.stop()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        return self.robot.move_to(position, quaternion)


def _robot(**kwargs):
    robot = make_sim_robot("square", **kwargs)
    robot.set_hole_pose(np.zeros(3), 0.0)
    robot.move_to(START, np.array([1.0, 0.0, 0.0, 0.0]))
    robot.tare()
    return robot


# translations (free, and down into the plate: a force exit), rotations about z and x, an insertion
ACTIONS = [
    (0, [1, 0, 0, 5, 0, 0, 0, 0, 0]),
    (0, [0, 0, -1, 2, 0, 0, 0, 0, 0]),
    (1, [0, 0, 0, 0, 0, 0, 1, 5, 0]),
    (1, [0, 0, 0, 0, 0.6, 0, 0, 5, 0]),
    (2, [0, 0, 0, 0, 0, 0, 0, 0, 3]),
    (0, [-1, 0.5, 0, 1, 0, 0, 0, 0, 0]),
]


@pytest.mark.parametrize("robot_kwargs", [{}, {"force_noise": 0.05, "torque_noise": 0.002, "filter_cutoff": 20.0, "seed": 3}])
def test_the_float_path_and_the_state_path_run_the_same_primitives(robot_kwargs):
    fast, slow = _robot(**robot_kwargs), _robot(**robot_kwargs)
    through = PassThrough(slow)
    workspace = PegTask().workspace(HolePose(np.zeros(3), 0.0))
    reasons = set()
    for k, x in ACTIONS:
        primitive = make_primitive(k, np.array(x, dtype=np.float64))
        a = PrimitiveController(fast, workspace).run(primitive)
        b = PrimitiveController(through, workspace).run(primitive)
        fields = ("exit_reason", "steps", "travel", "duration", "detail")
        assert [getattr(a, name) for name in fields] == [getattr(b, name) for name in fields]
        assert a.state.floats() == b.state.floats()
        reasons.add(a.exit_reason)
    assert through.commands > 0  # the pass-through robot was driven through command_twist
    assert {"travel", "force"} <= reasons


def test_command_twist_floats_are_the_states_floats():
    fast, slow = _robot(), _robot()
    twists = [DOWN] * 3 + [np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])] * 3 + [np.array([0.003, 0.0, 0.0, 0.05, 0.0, 0.0])]
    for twist in twists:
        values = fast.command_twist_floats(tuple(twist.tolist()))
        assert len(values) == 20
        assert values == slow.command_twist(twist).floats()
    assert fast.read_state().floats() == slow.read_state().floats()


def _moved(robot, twist, periods=3):
    before = robot.read_state().position
    for _ in range(periods):
        robot.command_twist(twist)
    return robot.read_state().position - before


@pytest.mark.parametrize("reset", ["stop", "move_to", "set_hole_pose"])
def test_a_twist_repeated_after_the_actuators_were_zeroed_moves_the_tool_again(reset):
    # stop, move_to and set_hole_pose zero the actuators' ctrl: the twist commanded before must be written again
    robot = _robot()
    first = _moved(robot, DOWN)
    assert first[2] < -1e-4
    if reset == "stop":
        robot.stop()
    elif reset == "move_to":
        robot.move_to(START, np.array([1.0, 0.0, 0.0, 0.0]))
    else:
        robot.set_hole_pose(np.array([1.0, 1.0, 0.0]), 0.0)  # far away: the tool, reset to the origin, is free
    again = _moved(robot, DOWN)
    assert again[2] == pytest.approx(first[2], rel=0.2)


def test_a_wrapper_that_hands_on_attributes_keeps_its_command_twist_in_the_loop():
    robot = _robot()
    seen = []

    class Spy:
        def __getattr__(self, name):
            return getattr(robot, name)

        def command_twist(self, twist):
            seen.append(np.array(twist))
            return robot.command_twist(twist)

    result = PrimitiveController(Spy()).run(make_primitive(0, np.array([1.0, 0, 0, 5, 0, 0, 0, 0, 0])))
    assert result.exit_reason == "travel" and len(seen) == result.steps
    # near the travel limit the controller slows down: the last twists are scaled copies of the first
    assert seen[0][0] == pytest.approx(0.005) and 0.0 < seen[-1][0] < seen[0][0]
    assert math.isclose(result.travel, 0.025, rel_tol=2e-3)


def test_the_controller_drives_the_simulated_robot_without_a_state_a_period(monkeypatch):
    robot = _robot()
    states = []
    real_command_twist = type(robot).command_twist
    monkeypatch.setattr(type(robot), "command_twist", lambda self, twist: states.append(1) or real_command_twist(self, twist))
    result = PrimitiveController(robot).run(make_primitive(2, np.array([0, 0, 0, 0, 0, 0, 0, 0, 3.0])))
    assert result.steps > 10 and states == []
