"""The robot server under hostile input, stalled clients and bad sensor data, in-process on loopback."""

import json
import math
import socket
import struct
import time

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import (
    MAX_DEPTH,
    PRE_AUTH_MAX_BYTES,
    ProtocolError,
    RemoteRobot,
    RemoteRobotError,
    decode_payload,
    encode_message,
)
from peg_envs.robots.server import RobotServer

TOKEN = "hostile-test-token-5f1c9a"
TWIST = np.array([0.01, 0.0, -0.005, 0.0, 0.0, 0.02])


class ClockedRobot(KinematicRobot):
    """Records when each command returned and each stop was called (monotonic clock)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.command_times: list[float] = []
        self.stop_times: list[float] = []
        self.nan_force = False

    def read_state(self):
        state = super().read_state()
        if self.nan_force:
            state.force[2] = math.nan
        return state

    def command_twist(self, twist):
        state = super().command_twist(twist)
        self.command_times.append(time.monotonic())
        return state

    def stop(self):
        self.stop_times.append(time.monotonic())
        return super().stop()


def serve(robot=None, **kwargs):
    options = {"port": 0, "token": TOKEN, "watchdog": 0.1, "max_message_bytes": 4096, **kwargs}
    return RobotServer(robot or ClockedRobot(), **options).start()


def connect(server, timeout=2.0, rcvbuf=None):
    sock = socket.socket()
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(timeout)
    sock.connect(server.address)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def read_reply(sock):
    """The next reply, or None once the server has closed the connection."""
    data = b""
    try:
        while len(data) < 4:
            chunk = sock.recv(4 - len(data))
            if not chunk:
                return None
            data += chunk
        (length,) = struct.unpack("!I", data)
        payload = b""
        while len(payload) < length:
            chunk = sock.recv(length - len(payload))
            if not chunk:
                return None
            payload += chunk
    except ConnectionResetError:
        return None
    return json.loads(payload)


def raw(payload: bytes) -> bytes:
    return struct.pack("!I", len(payload)) + payload


def request(op, args=None, token=TOKEN, request_id=1, version=1):
    return {"v": version, "id": request_id, "op": op, "token": token, "args": args or {}}


def assert_serves(server):
    with RemoteRobot(server.address, token=TOKEN, timeout=2.0) as remote:
        remote.command_twist(TWIST)
        remote.stop()


# --- decoding: bounded, finite-only -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "payload",
    [
        b"[" * 2000 + b"]" * 2000,
        b'{"a":' * 1000 + b"1" + b"}" * 1000,
        b'{"v":1,"args":' + b"[" * (MAX_DEPTH + 1) + b"]" * (MAX_DEPTH + 1) + b"}",
        b'{"x":1e999}',
        b'{"x":-1e999}',
        b'{"x":NaN}',
        b'{"x":Infinity}',
        b'{"x":' + b"9" * 400 + b"}",
    ],
    ids=["deep-list", "deep-object", "over-depth-limit", "1e999", "-1e999", "NaN", "Infinity", "huge-int"],
)
def test_decode_refuses_deep_and_non_finite_payloads(payload):
    with pytest.raises(ProtocolError) as error:
        decode_payload(payload)
    assert error.value.code == "bad_message"


def test_decode_accepts_brackets_inside_strings_and_the_depth_limit():
    nested = b"[" * (MAX_DEPTH - 1) + b"]" * (MAX_DEPTH - 1)
    message = decode_payload(b'{"s":"' + b"[{" * 500 + b'\\"]","n":' + nested + b"}")
    assert message["s"].startswith("[{[{") and message["s"].endswith('"]')


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_encode_refuses_non_finite_numbers(value):
    with pytest.raises(ProtocolError) as error:
        encode_message({"x": [1.0, value]})
    assert error.value.code == "out_of_range"


# --- authentication before decoding anything large or deep ------------------------------------------------


def test_nested_frame_without_token_does_not_kill_the_server():
    with serve() as server:
        for frame in (raw(b"[" * 1000 + b"]" * 1000), raw(b"[" * 500)):  # 2 KB, then 500 B (under the login limit)
            with connect(server) as sock:
                sock.sendall(frame)
                reply = read_reply(sock)
                assert reply is not None and reply["ok"] is False
                assert reply["error"]["code"] in {"too_large", "bad_message"}
        assert_serves(server)


def test_frames_before_login_are_limited_to_a_small_size():
    with serve(max_message_bytes=65536) as server:
        with connect(server) as sock:
            padded = request("hello", {"pad": "x" * PRE_AUTH_MAX_BYTES})
            sock.sendall(encode_message(padded))
            reply = read_reply(sock)
            assert reply["error"]["code"] == "too_large"
            assert read_reply(sock) is None  # closed
        with connect(server) as sock:  # once logged in, the full limit applies
            sock.sendall(encode_message(request("hello")))
            assert read_reply(sock)["ok"]
            sock.sendall(encode_message(request("configure", {"hole_position": [0.0] * 3, "hole_yaw": 0.0}, request_id=2)))
            assert read_reply(sock)["ok"]
            sock.sendall(encode_message(request("read_state", {}, request_id=3) | {"pad": "x" * 20000}))
            assert read_reply(sock)["ok"]


@pytest.mark.parametrize("version", [1.0, True, "1", None, [1]])
def test_version_must_be_the_integer_one(version):
    with serve() as server, connect(server) as sock:
        sock.sendall(encode_message(request("stop", version=version)))
        assert read_reply(sock)["error"]["code"] == "bad_version"


@pytest.mark.parametrize("request_id", [1.0, True, None, "7"])
def test_id_must_be_an_integer(request_id):
    with serve() as server, connect(server) as sock:
        sock.sendall(encode_message(request("stop", request_id=request_id)))
        assert read_reply(sock)["error"]["code"] == "bad_message"


# --- finite-only replies --------------------------------------------------------------------------------


def test_nan_from_the_driver_is_a_fault_and_the_server_survives():
    robot = ClockedRobot()
    with serve(robot) as server, RemoteRobot(server.address, token=TOKEN) as remote:
        remote.command_twist(TWIST)
        robot.nan_force = True
        stops = len(robot.stop_times)
        with pytest.raises(RobotFault, match="non-finite"):
            remote.command_twist(TWIST)
        assert len(robot.stop_times) > stops  # stopped at once, not by the watchdog later
        with pytest.raises(RobotFault, match="non-finite"):
            remote.read_state()
        robot.nan_force = False
        assert np.isfinite(remote.read_state().force).all()  # same connection, still served


@pytest.mark.parametrize("watchdog", [math.nan, math.inf, 0.0, -1.0])
def test_non_finite_watchdog_is_refused(watchdog):
    with pytest.raises(ValueError, match="watchdog"):
        RobotServer(KinematicRobot(), port=0, watchdog=watchdog)


@pytest.mark.parametrize(
    "option",
    ["max_linear_speed", "max_angular_speed", "login_timeout", "idle_timeout", "send_timeout", "quaternion_tolerance"],
)
def test_non_finite_server_limits_are_refused(option):
    for value in (math.nan, math.inf, -1.0):
        with pytest.raises(ValueError, match=option):
            RobotServer(KinematicRobot(), port=0, **{option: value})


def test_unencodable_extras_give_an_internal_error_not_a_crash():
    class Odd(ClockedRobot):
        def read_state(self):
            state = super().read_state()
            state.extras["thing"] = object()
            return state

    with serve(Odd()) as server, connect(server) as sock:
        sock.sendall(encode_message(request("read_state")))
        reply = read_reply(sock)
        assert reply["error"]["code"] == "internal" and "Traceback" not in reply["error"]["message"]
        sock.sendall(encode_message(request("hello", request_id=2)))
        assert read_reply(sock)["ok"]


# --- the watchdog fires whatever the socket does -----------------------------------------------------------


def test_watchdog_fires_while_the_client_stops_reading_replies():
    robot = ClockedRobot()
    watchdog = 1.0
    with serve(robot, watchdog=watchdog, max_message_bytes=65536) as server:
        sock = connect(server, rcvbuf=4096)
        try:
            # One command, then a flood of requests whose replies the client never reads: the server's send
            # buffer fills while the robot still holds the command's twist.
            blob = encode_message(request("command_twist", {"twist": TWIST.tolist()}))
            blob += encode_message(request("read_state", request_id=2)) * 40_000
            sock.setblocking(False)
            sent, deadline = 0, time.monotonic() + 0.5
            while sent < len(blob) and time.monotonic() < deadline:
                try:
                    sent += sock.send(blob[sent : sent + 65536])
                except BlockingIOError:
                    time.sleep(0.001)
            deadline = time.monotonic() + watchdog + 6.0
            while not robot.command_times and time.monotonic() < deadline:
                time.sleep(0.01)
            while not [t for t in robot.stop_times if t > robot.command_times[0]] and time.monotonic() < deadline:
                time.sleep(0.01)
            stops = [t for t in robot.stop_times if t > robot.command_times[-1]]
            assert stops, "the robot was never stopped"
            latency = stops[0] - robot.command_times[-1]
            # Before the fix the server sat in a blocking send for 5 s while the robot kept moving.
            assert latency < watchdog + 0.5, latency
        finally:
            sock.close()
        assert_serves(server)


# --- the connection slot: login and idle timeouts, failed tokens, busy ------------------------------------


def test_silent_connection_is_dropped_after_the_login_timeout():
    with serve(login_timeout=0.3) as server:
        silent = connect(server)
        start = time.monotonic()
        reply = read_reply(silent)  # the server closes it, with a reason
        assert time.monotonic() - start < 2.0
        assert reply is None or reply["error"]["code"] == "timeout"
        silent.close()
        assert_serves(server)


def test_silent_connection_does_not_hold_the_robot_meanwhile():
    with serve(login_timeout=30.0) as server:
        with connect(server) as silent, connect(server) as slow:
            slow.sendall(b"\x00\x00")  # half a header, then nothing
            assert_serves(server)  # neither an idle nor a half-sent login holds the slot
            assert silent.fileno() >= 0


def test_idle_client_is_dropped_and_the_robot_stopped():
    robot = ClockedRobot()
    with serve(robot, idle_timeout=0.4, watchdog=5.0) as server:
        remote = RemoteRobot(server.address, token=TOKEN)
        remote.command_twist(TWIST)
        commanded = time.monotonic()
        deadline = commanded + 3.0
        while not [t for t in robot.stop_times if t > commanded] and time.monotonic() < deadline:
            time.sleep(0.02)
        stop = [t for t in robot.stop_times if t > commanded]
        assert stop and stop[0] - commanded < 1.5
        with pytest.raises((RemoteRobotError, ConnectionError)):
            remote.read_state()
        remote.close()
        assert_serves(server)


def test_trickling_client_is_dropped_by_the_idle_timeout():
    with serve(idle_timeout=0.5) as server:
        sock = connect(server)
        sock.sendall(encode_message(request("hello")))
        assert read_reply(sock)["ok"]
        frame = encode_message(request("read_state", request_id=2))
        start = time.monotonic()
        closed = False
        for byte in frame[:-1]:  # one byte every 0.1 s: never a whole request
            try:
                sock.sendall(bytes([byte]))
            except OSError:
                closed = True
                break
            time.sleep(0.1)
            if time.monotonic() - start > 3.0:
                break
        reply = None if closed else read_reply(sock)
        assert closed or reply is None or reply["error"]["code"] == "timeout"
        assert time.monotonic() - start < 3.0
        sock.close()
        assert_serves(server)


def test_guessing_tokens_is_limited_per_connection():
    with serve(max_auth_failures=3, auth_lockout=0.0) as server:
        with connect(server) as sock:
            codes = []
            for attempt in range(10):
                try:
                    sock.sendall(encode_message(request("hello", token=f"guess{attempt}", request_id=attempt)))
                except OSError:
                    break
                reply = read_reply(sock)
                if reply is None:
                    break
                codes.append(reply["error"]["code"])
            assert codes == ["unauthorized"] * 3
        assert server.auth_failures == 3
        assert_serves(server)


def test_host_is_locked_out_after_too_many_failed_tokens():
    with serve(max_auth_failures=2, auth_lockout=0.5) as server:
        with connect(server) as sock:
            for attempt in range(2):
                sock.sendall(encode_message(request("hello", token="guess", request_id=attempt)))
                assert read_reply(sock)["error"]["code"] == "unauthorized"
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(server.address, token=TOKEN)  # even the right token, for the lockout
        time.sleep(0.6)
        assert_serves(server)


def test_busy_reply_names_no_address_and_comes_only_after_login():
    with serve() as server, RemoteRobot(server.address, token=TOKEN):
        host, _ = server.address
        with connect(server) as sock:
            sock.sendall(encode_message(request("hello", token="wrong")))
            reply = read_reply(sock)
            assert reply["error"]["code"] == "unauthorized"  # a stranger learns nothing about the holder
        with connect(server) as sock:
            sock.sendall(encode_message(request("hello")))
            reply = read_reply(sock)
            assert reply["error"]["code"] == "busy"
            assert host not in reply["error"]["message"] and ":" not in reply["error"]["message"]


def test_too_many_connections_waiting_to_log_in_are_refused():
    with serve(max_pending=2, login_timeout=30.0) as server:
        waiting = [connect(server) for _ in range(2)]
        time.sleep(0.1)
        with connect(server) as extra:
            reply = read_reply(extra)
            assert reply["error"]["code"] == "busy"
        for sock in waiting:
            sock.close()
        time.sleep(0.1)
        assert_serves(server)


# --- binding beyond loopback ---------------------------------------------------------------------------


def test_binding_beyond_loopback_requires_a_token_unless_waived():
    with pytest.raises(ValueError, match="token"):
        RobotServer(KinematicRobot(), host="0.0.0.0", port=0)
    RobotServer(KinematicRobot(), host="0.0.0.0", port=0, token=TOKEN).close()
    RobotServer(KinematicRobot(), host="0.0.0.0", port=0, allow_remote_without_token=True).close()
    RobotServer(KinematicRobot(), host="localhost", port=0).close()


def test_empty_token_is_refused():
    with pytest.raises(ValueError, match="token"):
        RobotServer(KinematicRobot(), port=0, token="")
