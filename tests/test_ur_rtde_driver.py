"""URRobot against stand-ins of ur_rtde's interfaces: what can be checked without an arm."""

import math

import numpy as np
import pytest

from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import RemoteRobot
from peg_envs.robots.server import RobotServer
from peg_envs.robots.ur_rtde import URRobot
from peg_envs.rotations import quat_angle, quat_conj, quat_mul, rotvec_to_quat

DOWN_POSE = [0.4, -0.1, 0.2, math.pi, 0.0, 0.0]  # TCP z axis pointing at the floor


class FakeControl:
    def __init__(self):
        self.calls = []
        self.accept = True

    def __getattr__(self, name):
        def record(*args):
            self.calls.append((name, args))
            answers = {"initPeriod": 123, "speedL": self.accept, "moveL": self.accept, "getAsyncOperationProgress": -1}
            return answers.get(name, True)

        return record


class FakeReceive:
    def __init__(self):
        self.pose = list(DOWN_POSE)
        self.speed = [0.001, 0.0, -0.002, 0.0, 0.0, 0.003]
        self.force = [0.5, -0.25, 3.0, 0.01, 0.02, -0.03]
        self.protective = False

    def getActualTCPPose(self):
        return self.pose

    def getActualTCPSpeed(self):
        return self.speed

    def getActualTCPForce(self):
        return self.force

    def getTimestamp(self):
        return 12.5

    def isProtectiveStopped(self):
        return self.protective

    def isEmergencyStopped(self):
        return False

    def disconnect(self):
        pass


def make(**kwargs):
    """A driver on stand-ins; without the controller watchdog unless asked, so that call sequences stay exact."""
    control, receive = FakeControl(), FakeReceive()
    kwargs.setdefault("controller_watchdog", None)
    return URRobot(control=control, receive=receive, **kwargs), control, receive


def test_tcp_pointing_down_is_the_upright_sim_tool():
    robot, _, _ = make()
    state = robot.read_state()
    np.testing.assert_allclose(state.position, DOWN_POSE[:3])
    assert quat_angle(state.quaternion) < 1e-9
    np.testing.assert_allclose(state.linear_velocity, [0.001, 0.0, -0.002])
    np.testing.assert_allclose(state.angular_velocity, [0.0, 0.0, 0.003])
    np.testing.assert_allclose(state.wrench, [0.5, -0.25, 3.0, 0.01, 0.02, -0.03])
    assert state.time == 12.5


def test_pose_conversion_round_trips():
    robot, _, _ = make()
    rng = np.random.default_rng(0)
    for _ in range(50):
        position = rng.uniform(-0.5, 0.5, 3)
        quaternion = rotvec_to_quat(rng.uniform(-0.3, 0.3, 3))
        back_position, back_quaternion = robot.tcp_pose_to_tool(robot.tool_to_tcp_pose(position, quaternion))
        np.testing.assert_allclose(back_position, position)
        assert quat_angle(quat_mul(back_quaternion, quat_conj(quaternion))) < 1e-9


def test_force_sign():
    robot, _, _ = make(force_sign=-1.0)
    np.testing.assert_allclose(robot.read_state().force, [-0.5, 0.25, -3.0])


def test_command_twist_is_one_speedl_period():
    robot, control, _ = make(acceleration=0.7)
    robot.command_twist(np.array([0.005, 0.0, 0.0, 0.0, 0.0, 0.01]))
    assert [name for name, _ in control.calls] == ["initPeriod", "speedL", "waitPeriod"]
    assert control.calls[1][1] == ([0.005, 0.0, 0.0, 0.0, 0.0, 0.01], 0.7, 0.0)
    assert control.calls[2][1] == (123,)


def test_protective_stop_and_refusal_raise_robot_fault():
    robot, control, receive = make()
    receive.protective = True
    with pytest.raises(RobotFault, match="protective"):
        robot.command_twist(np.zeros(6))
    assert not any(name == "speedL" for name, _ in control.calls)
    receive.protective = False
    control.accept = False
    with pytest.raises(RobotFault, match="speedL"):
        robot.command_twist(np.zeros(6))
    with pytest.raises(RobotFault, match="moveL"):
        robot.move_to(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))


def test_move_to_moves_linearly_then_tares():
    robot, control, _ = make(move_speed=0.02, move_acceleration=0.1, tcp_offset=[0, 0, 0.15, 0, 0, 0], tare_on_move=True)
    robot.move_to(np.array([0.4, -0.1, 0.25]), np.array([1.0, 0.0, 0.0, 0.0]))
    names = [name for name, _ in control.calls]
    assert names == ["setTcp", "speedStop", "moveL", "zeroFtSensor"]
    pose, speed, acceleration = control.calls[2][1]
    np.testing.assert_allclose(pose[:3], [0.4, -0.1, 0.25])
    assert np.linalg.norm(pose[3:]) == pytest.approx(math.pi)  # half a turn: TCP pointing down
    assert (speed, acceleration) == (0.02, 0.1)


def test_needs_a_host_or_interfaces():
    with pytest.raises(ValueError, match="host"):
        URRobot()


def test_served_over_the_bridge():
    robot, control, _ = make()
    with RobotServer(robot, port=0).start() as server, RemoteRobot(server.address) as remote:
        assert remote.control_period == 0.002
        np.testing.assert_allclose(remote.command_twist(np.zeros(6)).force, [0.5, -0.25, 3.0])
    assert ("stopScript", ()) in control.calls  # closing the server closes the driver


def test_the_real_interfaces_have_the_methods_called():
    rtde_control = pytest.importorskip("rtde_control", reason="ur_rtde is optional; pip install ur_rtde")
    rtde_receive = pytest.importorskip("rtde_receive")
    for name in ("initPeriod", "speedL", "waitPeriod", "speedStop", "moveL", "zeroFtSensor", "setTcp", "stopScript",
                 "setWatchdog", "kickWatchdog", "isProgramRunning", "reuploadScript", "getAsyncOperationProgress"):
        assert hasattr(rtde_control.RTDEControlInterface, name), name
    for name in ("getActualTCPPose", "getActualTCPSpeed", "getActualTCPForce", "getTimestamp", "isProtectiveStopped"):
        assert hasattr(rtde_receive.RTDEReceiveInterface, name), name


def test_controller_watchdog_is_set_and_kicked_by_every_command():
    robot, control, _ = make(controller_watchdog=0.05)
    assert control.calls[0] == ("setWatchdog", (20.0,))
    control.calls.clear()
    robot.command_twist(np.array([0.005, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert [name for name, _ in control.calls] == ["kickWatchdog", "initPeriod", "speedL", "waitPeriod"]
    control.calls.clear()
    robot.stop()
    assert [name for name, _ in control.calls] == ["speedStop", "kickWatchdog"]


def test_controller_watchdog_after_an_idle_spell_uploads_the_script_again():
    robot, control, _ = make(controller_watchdog=0.05)
    robot._last_kick -= 1.0  # a second without a command: the controller has ended the script
    control.__dict__["isProgramRunning"] = lambda: control.calls.append(("isProgramRunning", ())) or False
    control.calls.clear()
    robot.command_twist(np.zeros(6))
    assert [name for name, _ in control.calls][:3] == ["isProgramRunning", "reuploadScript", "kickWatchdog"]
    control.calls.clear()
    robot.command_twist(np.zeros(6))  # kicked just now: no check
    assert control.calls[0][0] == "kickWatchdog"


def test_move_to_with_the_controller_watchdog_is_asynchronous_and_kicked():
    robot, control, _ = make(controller_watchdog=0.05)
    progress = iter([0, 0, 1, -1])
    control.__dict__["getAsyncOperationProgress"] = lambda: next(progress)
    control.calls.clear()
    robot.move_to(np.array([0.4, -0.1, 0.25]), np.array([1.0, 0.0, 0.0, 0.0]))
    names = [name for name, _ in control.calls]
    assert names[:3] == ["kickWatchdog", "speedStop", "moveL"] and control.calls[2][1][3] is True
    assert names.count("kickWatchdog") == 4  # before the move, then once for each of the 3 periods it ran


def test_without_set_watchdog_in_the_interface_none_is_used():
    class OldControl(FakeControl):
        setWatchdog = None

    control, receive = OldControl(), FakeReceive()
    robot = URRobot(control=control, receive=receive)
    assert robot.controller_watchdog is None
    robot.command_twist(np.zeros(6))
    assert "kickWatchdog" not in [name for name, _ in control.calls]
