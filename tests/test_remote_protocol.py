"""The client and server of peg_envs.robots.remote, in one process, over loopback."""

import json
import socket
import struct
import time

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import RemoteRobot, RemoteRobotError, RobotConnectionError, encode_message, state_from_dict
from peg_envs.robots.safety import SafetyRobot
from peg_envs.robots.server import RobotServer

TOKEN = "protocol-test-token"
TWIST = np.array([0.01, 0.0, -0.005, 0.0, 0.0, 0.02])


@pytest.fixture
def served():
    robot = KinematicRobot()
    server = RobotServer(robot, port=0, token=TOKEN, watchdog=0.1, max_message_bytes=4096).start()
    try:
        yield robot, server
    finally:
        server.close()


def raw_connection(server):
    sock = socket.create_connection(server.address, timeout=2.0)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def read_reply(sock):
    header = b""
    while len(header) < 4:
        chunk = sock.recv(4 - len(header))
        if not chunk:
            return None
        header += chunk
    (length,) = struct.unpack("!I", header)
    payload = b""
    while len(payload) < length:
        payload += sock.recv(length - len(payload))
    return json.loads(payload)


def raw(payload: bytes) -> bytes:
    return struct.pack("!I", len(payload)) + payload


def request(op, args=None, token=TOKEN, request_id=1):
    return {"v": 1, "id": request_id, "op": op, "token": token, "args": args or {}}


def test_round_trip_matches_local_robot(served):
    robot, server = served
    reference = KinematicRobot()
    with RemoteRobot(server.address, token=TOKEN) as remote:
        assert remote.control_period == robot.control_period
        assert remote.watchdog == 0.1
        assert remote.extensions == {"configure"}  # the kinematic robot has no tare and no fault latch
        assert remote.tare().time == 0.0  # without a sensor to zero, tare only reads the state
        for _ in range(20):
            state = remote.command_twist(TWIST)
            expected = reference.command_twist(TWIST)
        np.testing.assert_array_equal(state.position, expected.position)  # JSON floats round-trip exactly
        np.testing.assert_array_equal(state.angular_velocity, expected.angular_velocity)
        assert state.time == expected.time
        np.testing.assert_array_equal(state.extras["commands"], 20)
        state = remote.move_to(np.array([0.01, 0.02, 0.03]), np.array([1.0, 0.0, 0.0, 0.0]))
        np.testing.assert_array_equal(state.position, [0.01, 0.02, 0.03])
        assert not np.any(remote.stop().linear_velocity)
        remote.configure(hole_position=np.array([0.001, 0.0, 0.0]), hole_yaw=0.01)
        assert robot.configured == {"hole_position": [0.001, 0.0, 0.0], "hole_yaw": 0.01}
        with pytest.raises(RemoteRobotError) as error:
            remote.reset_fault()  # a bare robot has no fault to reset
        assert error.value.code == "unsupported"


@pytest.mark.parametrize(
    "frame, code",
    [
        (raw(b"not json!"), "bad_message"),
        (raw(b"\xff\xfe\x00\x01"), "bad_message"),
        (encode_message([1, 2, 3]), "bad_message"),
        (raw(b'{"v":1,"id":1,"op":"stop","token":"protocol-test-token","x":NaN}'), "bad_message"),
        (encode_message({"v": 2, "id": 1, "op": "stop", "token": TOKEN}), "bad_version"),
        (encode_message({"v": 1, "id": "one", "op": "stop", "token": TOKEN}), "bad_message"),
        (encode_message(request("stop", token=None)), "unauthorized"),
        (encode_message(request("stop", token="guess")), "unauthorized"),
        (encode_message(request("self_destruct")), "unknown_op"),
        (encode_message(request("command_twist", {"twist": [0.0] * 5})), "out_of_range"),
        (encode_message(request("command_twist", {"twist": [0.0] * 5 + ["fast"]})), "out_of_range"),
        (encode_message(request("command_twist", {"twist": [5.0, 0, 0, 0, 0, 0]})), "out_of_range"),
        (raw(b'{"v":1,"id":1,"op":"command_twist","token":"protocol-test-token",'
             b'"args":{"twist":[1e999,0,0,0,0,0]}}'), "bad_message"),
        (encode_message(request("move_to", {"position": [0, 0, 0], "quaternion": [2.0, 0, 0, 0]})), "out_of_range"),
        (encode_message(request("configure", {"no_such_option": 1})), "out_of_range"),
    ],
)
def test_bad_messages_are_refused_and_the_server_keeps_serving(served, frame, code):
    robot, server = served
    with raw_connection(server) as sock:
        sock.sendall(frame)
        reply = read_reply(sock)
        assert reply["ok"] is False and reply["error"]["code"] == code, reply
        # The same connection still serves a good request.
        sock.sendall(encode_message(request("command_twist", {"twist": TWIST.tolist()}, request_id=7)))
        reply = read_reply(sock)
        assert reply["ok"] and reply["id"] == 7
        assert state_from_dict(reply["result"]["state"]).extras["commands"] == 1
    assert robot.commands == 1


def test_oversized_message_is_refused_and_connection_closed(served):
    robot, server = served
    with raw_connection(server) as sock:
        sock.sendall(struct.pack("!I", 10_000_000) + b"x" * 1000)
        reply = read_reply(sock)
        assert reply["error"]["code"] == "too_large"
        assert read_reply(sock) is None  # the stream cannot be resynchronised: closed
    with RemoteRobot(server.address, token=TOKEN) as remote:
        remote.command_twist(TWIST)
    assert robot.commands == 1


def test_client_without_token_cannot_connect(served):
    _, server = served
    with pytest.raises(RemoteRobotError) as error:
        RemoteRobot(server.address, token="wrong")
    assert error.value.code == "unauthorized"


def test_second_client_is_refused_while_one_holds_the_robot(served):
    _, server = served
    with RemoteRobot(server.address, token=TOKEN):
        with pytest.raises(RemoteRobotError) as error:
            RemoteRobot(server.address, token=TOKEN)
        assert error.value.code == "busy"
    with RemoteRobot(server.address, token=TOKEN) as remote:  # free again once the first one left
        remote.read_state()


def test_watchdog_stops_a_silent_moving_robot(served):
    robot, server = served
    with RemoteRobot(server.address, token=TOKEN) as remote:
        remote.command_twist(TWIST)
        stops = robot.stops
        deadline = time.monotonic() + 2.0
        while robot.stops == stops and time.monotonic() < deadline:
            time.sleep(0.02)
        assert robot.stops == stops + 1 and server.watchdog_stops == 1
        assert not np.any(remote.read_state().linear_velocity)
        # A robot at rest is not stopped again and again.
        remote.stop()
        stops = robot.stops
        time.sleep(0.3)
        assert robot.stops == stops and server.watchdog_stops == 1


def test_disconnect_stops_the_robot(served):
    robot, server = served
    remote = RemoteRobot(server.address, token=TOKEN)
    remote.command_twist(TWIST)
    stops = robot.stops
    remote.close()
    deadline = time.monotonic() + 2.0
    while robot.stops == stops and time.monotonic() < deadline:
        time.sleep(0.01)
    assert robot.stops > stops


def test_safety_fault_travels_as_robot_fault_and_needs_explicit_reset():
    robot = KinematicRobot(position=[0.0, 0.0, 0.001])
    with RobotServer(SafetyRobot(robot, max_force=3.0), port=0).start() as server, RemoteRobot(server.address) as remote:
        with pytest.raises(RobotFault, match="force"):
            for _ in range(100):
                remote.command_twist(np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0]))
        assert not np.any(robot.twist)
        with pytest.raises(RobotFault, match="latched"):
            remote.command_twist(np.zeros(6))
        remote.reset_fault()
        remote.move_to(np.array([0.0, 0.0, 0.01]), np.array([1.0, 0.0, 0.0, 0.0]))


def test_lost_server_raises_connection_error():
    server = RobotServer(KinematicRobot(), port=0).start()
    remote = RemoteRobot(server.address)
    remote.read_state()
    server.close()
    with pytest.raises(RobotConnectionError, match="lost the robot server"):
        remote.command_twist(TWIST)
    with pytest.raises(RobotConnectionError):
        remote.read_state()


def test_nothing_listening_raises_connection_error():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(RobotConnectionError, match="cannot connect"):
        RemoteRobot(("127.0.0.1", port), timeout=1.0)
