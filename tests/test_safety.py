import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.robots.base import RobotFault
from peg_envs.robots.safety import SafetyRobot

DOWN = np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])


def make(**limits):
    robot = KinematicRobot(position=[0.0, 0.0, 0.001], floor_z=0.0, stiffness=2000.0)
    return robot, SafetyRobot(robot, **limits)


def test_force_above_limit_stops_and_latches():
    robot, safe = make(max_force=5.0)
    with pytest.raises(RobotFault, match="force"):
        for _ in range(200):  # 2000 N/m reaches 5 N after 2.5 mm of penetration, about 70 periods
            safe.command_twist(DOWN)
    assert safe.faulted and "force" in safe.fault
    assert robot.stops >= 1 and not np.any(robot.twist)
    commands = robot.commands
    depth = robot.position[2]
    # The force limit was crossed by at most one control period of travel.
    assert -depth * 2000.0 < 5.0 + 2000.0 * 0.01 * robot.control_period + 1e-9
    # Nothing moves the robot until the fault is reset, not even a harmless command.
    with pytest.raises(RobotFault, match="latched"):
        safe.command_twist(np.zeros(6))
    with pytest.raises(RobotFault, match="latched"):
        safe.move_to(np.array([0.0, 0.0, 0.02]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert robot.commands == commands
    safe.stop()  # stopping is always allowed
    safe.read_state()
    safe.reset_fault()
    assert not safe.faulted
    safe.move_to(np.array([0.0, 0.0, 0.02]), np.array([1.0, 0.0, 0.0, 0.0]))
    safe.command_twist(DOWN)
    assert robot.commands == commands + 1


def test_commanded_speed_limit():
    robot, safe = make(max_linear_speed=0.02, max_angular_speed=0.1)
    safe.command_twist(np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]))
    with pytest.raises(RobotFault, match="speed"):
        safe.command_twist(np.array([0.03, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert robot.commands == 1 and robot.stops == 1
    safe.reset_fault()
    with pytest.raises(RobotFault, match="angular"):
        safe.command_twist(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2]))
    safe.reset_fault()
    with pytest.raises(RobotFault, match="malformed"):
        safe.command_twist(np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert robot.commands == 1


def test_workspace_blocks_the_command_that_would_leave_it():
    robot, safe = make(workspace_low=[-0.01, -0.01, 0.0005], workspace_high=[0.01, 0.01, 0.05], max_force=1e9)
    with pytest.raises(RobotFault, match="workspace"):
        for _ in range(100):
            safe.command_twist(DOWN)
    # The refused command was never executed: the tool is still inside.
    assert robot.position[2] >= 0.0005
    safe.reset_fault()
    with pytest.raises(RobotFault, match="outside the workspace"):
        safe.move_to(np.array([0.5, 0.0, 0.02]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert robot.position[0] == 0.0


def test_read_state_latches_without_raising():
    robot, safe = make(max_force=1.0)
    robot.position[2] = -0.001  # 2 N into the floor, moved by something outside the wrapper
    state = safe.read_state()
    assert state.force[2] == pytest.approx(2.0)
    assert safe.faulted and robot.stops == 1


def test_fault_of_wrapped_robot_is_latched():
    robot, safe = make()

    def failing(twist):
        raise RobotFault("protective stop")

    robot.command_twist = failing
    with pytest.raises(RobotFault, match="protective stop"):
        safe.command_twist(np.zeros(6))
    assert safe.faulted


def test_bad_workspace_rejected():
    with pytest.raises(ValueError):
        SafetyRobot(KinematicRobot(), workspace_low=[0, 0, 1], workspace_high=[1, 1, 0])
