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


# --- tare, non-finite readings, validated limits ------------------------------------------------------


class TaringRobot(KinematicRobot):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.offset = 0.0
        self.tares = 0
        self.nan_field = None

    def read_state(self):
        state = super().read_state()
        state.force[2] -= self.offset
        if self.nan_field is not None:
            getattr(state, self.nan_field)[0] = np.nan
        return state

    def tare(self):
        self.tares += 1
        self.offset += self.stiffness * max(0.0, self.floor_z - self.position[2])


def test_tare_refused_under_load_and_while_faulted():
    robot = TaringRobot(position=[0.0, 0.0, -0.021], floor_z=0.0, stiffness=2000.0)  # pressed in: 42 N
    safe = SafetyRobot(robot, max_force=1e3, max_tare_force=5.0)
    with pytest.raises(RobotFault, match="tare refused"):
        safe.tare()
    assert robot.tares == 0
    assert safe.read_state().force[2] == pytest.approx(42.0)  # the load still reads as a load
    robot.position[2] = -0.001  # 2 N: below the tare limit
    safe.tare()
    assert robot.tares == 1
    safe._trip("test fault")
    with pytest.raises(RobotFault, match="latched"):
        safe.tare()
    assert robot.tares == 1


@pytest.mark.parametrize("field", ["force", "torque", "position", "quaternion", "linear_velocity", "angular_velocity"])
def test_non_finite_reading_is_a_fault(field):
    robot, safe = TaringRobot(position=[0.0, 0.0, 0.01]), None
    safe = SafetyRobot(robot)
    robot.nan_field = field
    with pytest.raises(RobotFault, match="non-finite"):
        safe.command_twist(np.zeros(6))
    assert safe.faulted and "non-finite" in safe.fault


def test_infinite_force_is_a_fault_not_a_pass():
    robot = TaringRobot(position=[0.0, 0.0, 0.01])
    safe = SafetyRobot(robot)
    robot.offset = -np.inf
    with pytest.raises(RobotFault, match="non-finite"):
        safe.command_twist(np.zeros(6))
    with pytest.raises(RobotFault):
        safe.tare()


def test_non_finite_move_to_target_is_refused():
    robot, safe = make()
    with pytest.raises(RobotFault, match="malformed"):
        safe.move_to(np.array([0.0, 0.0, 0.02]), np.array([np.nan, 0.0, 0.0, 0.0]))
    assert robot.position[2] == pytest.approx(0.001)


@pytest.mark.parametrize(
    "option",
    ["max_linear_speed", "max_angular_speed", "max_force", "max_torque", "measured_speed_factor", "max_tare_force"],
)
@pytest.mark.parametrize("value", [np.nan, np.inf, -1.0, 0.0])
def test_non_finite_or_non_positive_limits_rejected(option, value):
    with pytest.raises(ValueError, match=option):
        SafetyRobot(KinematicRobot(), **{option: value})


def test_non_finite_workspace_rejected():
    with pytest.raises(ValueError, match="workspace_low"):
        SafetyRobot(KinematicRobot(), workspace_low=[np.nan, 0, 0], workspace_high=[1, 1, 1])
