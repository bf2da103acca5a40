"""The robot stack against a second hostile-input probe: linear decoding, per-host lockout, any token string, the
twin's fault latch, the command line's ranges, signals, a client that checks its server, and a workspace that holds
for an arm that keeps its last twist. In-process or as subprocesses, loopback only, each test bounded in time."""

from __future__ import annotations

import json
import socket
import struct
import time

import numpy as np
import pytest
from kinematic_robot import KinematicRobot

from peg_envs.robots.protocol import MAX_DEPTH, decode_payload, encode_message, nesting_depth_exceeds
from peg_envs.robots.remote import RemoteRobot, RemoteRobotError
from peg_envs.robots.server import RobotServer

TOKEN = "adversary-test-token-0b6d4e91"


def serve(robot=None, **kwargs):
    options = {"port": 0, "token": TOKEN, "watchdog": 0.1, "max_message_bytes": 65536, **kwargs}
    return RobotServer(robot or KinematicRobot(), **options).start()


def raw(payload: bytes) -> bytes:
    return struct.pack("!I", len(payload)) + payload


def request(op, args=None, token=TOKEN, request_id=1):
    return {"v": 1, "id": request_id, "op": op, "token": token, "args": args or {}}


def connect(server, timeout=2.0):
    sock = socket.create_connection(server.address, timeout=timeout)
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
    except (ConnectionResetError, TimeoutError):
        return None
    return json.loads(payload)


# --- decoding is linear in the frame size ----------------------------------------------------------------

WORST_FRAMES = {
    "escaped-quotes": b'"' + b'\\"' * 32000 + b"[" * (MAX_DEPTH + 1),
    "escaped-quotes-closed": b'{"s":"' + b'\\"' * 32000 + b'","n":' + b"[" * (MAX_DEPTH + 1) + b"]" * (MAX_DEPTH + 1) + b"}",
    "brackets": b"[]" * 32768,
    "quotes": b'"[' * 32768,
    "backslashes": b'"' + b"\\" * 65000 + b"[" * 40,
}


@pytest.mark.parametrize("name", list(WORST_FRAMES))
def test_depth_check_is_linear_in_the_frame_size(name):
    payload = WORST_FRAMES[name]
    start = time.perf_counter()
    nesting_depth_exceeds(payload, MAX_DEPTH)
    assert time.perf_counter() - start < 0.15  # a 64 KiB frame; the quadratic scan took seconds for half of it


def test_depth_check_still_tells_strings_from_structure():
    assert not nesting_depth_exceeds(b'{"s":"' + b"[{" * 500 + b'\\"]"}', MAX_DEPTH)
    assert nesting_depth_exceeds(b'["\\\\",' + b"[" * MAX_DEPTH + b"]" * (MAX_DEPTH + 1), MAX_DEPTH)  # an escaped backslash
    assert not nesting_depth_exceeds(b"[" * MAX_DEPTH + b"]" * MAX_DEPTH, MAX_DEPTH)
    message = decode_payload(b'{"s":"\\"[[","n":' + b"[" * (MAX_DEPTH - 1) + b"]" * (MAX_DEPTH - 1) + b"}")
    assert message["s"] == '"[['


def test_worst_accepted_frame_does_not_delay_the_watchdog():
    robot = KinematicRobot()
    with serve(robot, watchdog=0.1) as server, connect(server) as sock:
        sock.sendall(encode_message(request("command_twist", {"twist": [0.01, 0, 0, 0, 0, 0]})))
        assert read_reply(sock)["ok"]
        moved_at = time.monotonic()
        payload = b'{"v":1,"id":2,"op":"read_state","token":"' + TOKEN.encode() + b'","s":"' + b'\\"' * 32000 + b"[" * 40
        for _ in range(3):
            sock.sendall(raw(payload[: 65536 - 4]))
        deadline = time.monotonic() + 2.0
        while robot.stops == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert robot.stops >= 1 and time.monotonic() - moved_at < 0.3


def test_malformed_frames_before_login_count_towards_the_lockout():
    with serve(max_auth_failures=3, auth_lockout=5.0) as server:
        for _ in range(3):
            with connect(server) as sock:
                sock.sendall(raw(b'"' + b'\\"' * 400 + b"[" * 40))
                assert read_reply(sock)["error"]["code"] == "bad_message"
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(server.address, token=TOKEN, timeout=2.0)


def test_oversized_frames_before_login_count_towards_the_lockout():
    with serve(max_auth_failures=2, auth_lockout=5.0) as server:
        for _ in range(2):
            with connect(server) as sock:
                sock.sendall(struct.pack("!I", 5000) + b"{")
                assert read_reply(sock)["error"]["code"] == "too_large"
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(server.address, token=TOKEN, timeout=2.0)


# --- lockout per host, with backoff; strong tokens -----------------------------------------------------------


def test_lockout_counts_per_host_not_per_connection():
    with serve(max_auth_failures=3, auth_lockout=5.0) as server:
        for attempt in range(3):  # one guess per connection, each on a fresh connection
            with connect(server) as sock:
                sock.sendall(encode_message(request("hello", token=f"guess-{attempt}")))
                assert read_reply(sock)["error"]["code"] == "unauthorized"
        assert server.auth_failures == 3
        with connect(server) as sock:  # the host is refused at once, before it can send anything
            reply = read_reply(sock)
            assert reply is not None and reply["error"]["code"] == "unauthorized"


def test_lockouts_of_a_host_double():
    with serve(max_auth_failures=1, auth_lockout=0.3) as server:
        def guess():
            with connect(server) as sock:
                sock.sendall(encode_message(request("hello", token="wrong-guess")))
                return read_reply(sock)["error"]["message"]

        assert "closing" in guess()
        time.sleep(0.35)  # the first lockout (0.3 s) is over
        assert "closing" in guess()  # the second lasts 0.6 s
        time.sleep(0.3)
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(server.address, token=TOKEN, timeout=2.0)
        time.sleep(0.45)
        RemoteRobot(server.address, token=TOKEN, timeout=2.0).close()  # a valid login, and the host is forgiven


def test_pending_connections_of_a_locked_out_host_are_closed():
    with serve(max_auth_failures=2, auth_lockout=5.0, login_timeout=30.0) as server:
        waiting = connect(server)
        time.sleep(0.05)
        for attempt in range(2):
            with connect(server) as sock:
                sock.sendall(encode_message(request("hello", token=f"guess-{attempt}")))
                read_reply(sock)
        waiting.settimeout(1.0)
        data = waiting.recv(4096)  # closed at once (a timeout here means it was left waiting)
        assert data == b"" or b"unauthorized" in data
        waiting.close()


@pytest.mark.parametrize("token", ["short", "change-me", "x" * 15])
def test_short_tokens_are_refused(token):
    with pytest.raises(ValueError, match="16"):
        RobotServer(KinematicRobot(), port=0, token=token)


# --- any token string --------------------------------------------------------------------------------------


@pytest.mark.parametrize("token", ["\ud800", "\udfff" * 20, TOKEN[:-1] + "\ud800", "\x00"])
def test_token_check_handles_any_string(token, caplog):
    with serve(max_auth_failures=5) as server, connect(server) as sock:
        sock.sendall(encode_message(request("hello", token=token)))
        reply = read_reply(sock)
        assert reply is not None and reply["error"]["code"] == "unauthorized"
        assert server.auth_failures == 1
    assert "Traceback" not in caplog.text and "UnicodeEncodeError" not in caplog.text


def test_surrogate_token_is_refused_by_the_server_constructor():
    with pytest.raises(ValueError, match="UTF-8"):
        RobotServer(KinematicRobot(), port=0, token="a-long-enough-token-\udcff")


# --- the command line's token rules ----------------------------------------------------------------------


def cli_error(argv, capsys, monkeypatch, env=None):
    from peg_envs.robots.server_cli import parse_args

    monkeypatch.delenv("PEG_ROBOT_TOKEN", raising=False)
    for key, value in (env or {}).items():
        monkeypatch.setenv(key, value)
    with pytest.raises(SystemExit) as error:
        parse_args(argv)
    assert error.value.code == 2
    text = capsys.readouterr().err
    assert "Traceback" not in text and text.strip().splitlines()[-1].startswith("peg-robot-server: error:")
    return text


def test_cli_refuses_short_tokens(capsys, monkeypatch, tmp_path):
    assert "16" in cli_error(["--token", "change-me"], capsys, monkeypatch)
    assert "PEG_ROBOT_TOKEN" in cli_error([], capsys, monkeypatch, env={"PEG_ROBOT_TOKEN": "short"})
    path = tmp_path / "token"
    path.write_text("short\n")
    assert "--token-file" in cli_error(["--token-file", str(path)], capsys, monkeypatch)


def test_cli_refuses_a_token_that_is_not_utf8(capsys, monkeypatch, tmp_path):
    # what os.environ holds for a variable whose bytes are not UTF-8 (surrogateescape)
    text = cli_error([], capsys, monkeypatch, env={"PEG_ROBOT_TOKEN": "a-long-enough-token-\udcff"})
    assert "PEG_ROBOT_TOKEN" in text and "UTF-8" in text
    path = tmp_path / "token"
    path.write_bytes(b"a-long-enough-token-\xff\n")
    assert "UTF-8" in cli_error(["--token-file", str(path)], capsys, monkeypatch)


def test_server_process_refuses_a_non_utf8_environment_token():
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environb, b"PYTHONPATH": os.fsencode(f"{Path(__file__).parent}{os.pathsep}{Path(__file__).parent.parent}"),
           b"PEG_ROBOT_TOKEN": b"a-long-enough-token-\xff\xfe"}
    result = subprocess.run([sys.executable, "-m", "peg_envs.robots.server", "--robot", "kinematic_robot:make_kinematic_robot",
                             "--port", "0"], capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode == 2 and "PEG_ROBOT_TOKEN" in result.stderr and "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("peg-robot-server: error: PEG_ROBOT_TOKEN") and sum("error" in line for line in lines) == 1


# --- the twin latches faults and sees MuJoCo's own resets ------------------------------------------------


def diverge(twin):
    """Make the next physics step hit MuJoCo's own reset of a huge state (the first step after a reset)."""
    twin.robot.data.qvel[0] = 1e300


def test_twin_refuses_non_finite_and_far_move_targets():
    from peg_envs.robots.base import RobotFault
    from peg_envs.robots.twin import make_twin

    twin = make_twin()
    before = twin.read_state().position
    for target in ([1e308, 0.0, 0.0], [np.nan, 0.0, 0.0], [0.0, 0.0, 2.0]):
        with pytest.raises(RobotFault, match="refused"):
            twin.move_to(np.array(target), np.array([1.0, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(twin.read_state().position, before)
    twin.move_to(np.array([0.0, 0.0, 0.03]), np.array([1.0, 0.0, 0.0, 0.0]))  # refusals latch nothing


def test_twin_sees_mujocos_reset_in_the_first_period_after_a_reset():
    from peg_envs.robots.base import RobotFault
    from peg_envs.robots.twin import make_twin

    twin = make_twin()
    diverge(twin)
    with pytest.raises(RobotFault, match="unstable"):
        twin.command_twist(np.zeros(6))
    with pytest.raises(RobotFault, match="latched"):
        twin.command_twist(np.zeros(6))


def test_twin_latches_a_fault_across_configure_until_reset_fault():
    from peg_envs.real import PegRealEnv, configure_twin
    from peg_envs.robots.base import RobotFault
    from peg_envs.robots.twin import make_twin

    twin = make_twin()
    env = PegRealEnv(twin, reset_hook=configure_twin)
    env.reset(seed=0)
    diverge(twin)
    with pytest.raises(RobotFault):
        twin.command_twist(np.zeros(6))
    for seed in (1, 2):  # every reset is refused, not only the first
        with pytest.raises(RobotFault, match="latched"):
            env.reset(seed=seed)
    twin.reset_fault()
    env.reset(seed=3)
    assert np.isfinite(twin.command_twist(np.zeros(6)).position).all()
    env.close()


# --- the command line validates every number against a documented range ------------------------------------


@pytest.mark.parametrize(
    ("option", "value"),
    [("--port", "70000"), ("--port", "-1"), ("--watchdog", "1e300"), ("--watchdog", "11"), ("--max-linear-speed", "1e308"),
     ("--max-angular-speed", "100"), ("--max-message-bytes", "4000000000"), ("--max-message-bytes", "4e9"),
     ("--login-timeout", "1e9"), ("--idle-timeout", "1e300"), ("--send-timeout", "1e300"), ("--auth-lockout", "1e300"),
     ("--max-auth-failures", "1000000"), ("--max-force", "1e308"), ("--max-torque", "1e308"), ("--max-tare-force", "1e9"),
     ("--workspace", "-1e300,0,0,1,1,1")],
)
def test_cli_refuses_absurd_finite_values(option, value, capsys, monkeypatch):
    text = cli_error([option, value], capsys, monkeypatch)
    assert option in text.strip().splitlines()[-1]


def test_cli_help_states_every_numeric_range():
    from peg_envs.robots.server_cli import build_parser

    parser = build_parser()
    for action in parser._actions:
        if action.type is not None and action.option_strings and action.option_strings[0] not in ("--robot-arg",):
            assert any(word in action.help for word in ("at most", " to ", "within")), action.option_strings


def test_server_process_with_port_70000_prints_one_line():
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "PYTHONPATH": f"{Path(__file__).parent}{os.pathsep}{Path(__file__).parent.parent}"}
    result = subprocess.run([sys.executable, "-m", "peg_envs.robots.server", "--port", "70000"], capture_output=True,
                            text=True, timeout=60, env=env)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("peg-robot-server: error: argument --port")


# --- every catchable terminating signal stops the robot before the server exits --------------------------


@pytest.mark.parametrize("name", ["SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGTERM", "SIGINT", "SIGALRM"])
def test_terminating_signals_stop_the_robot_before_exit(name, tmp_path):
    import signal

    from robot_server_process import server_process

    log = tmp_path / "robot.log"
    args = ("--robot", "kinematic_robot:make_logging_robot", "--robot-arg", f"log={json.dumps(str(log))}",
            "--token", TOKEN, "--watchdog", "5")
    with server_process(*args) as (process, address):
        remote = RemoteRobot(address, token=TOKEN, timeout=2.0)
        remote.command_twist(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))  # moving; the watchdog would take 5 s
        process.send_signal(getattr(signal, name))
        assert process.wait(timeout=5) == 0
        remote.close()
    lines = log.read_text().split()
    assert "stop" in lines and lines.index("stop") < lines.index("close")


def test_a_signal_ignored_at_start_stays_ignored(tmp_path):
    """Started under nohup (SIGHUP ignored), the server outlives a hangup and still stops the robot on SIGTERM."""
    import signal

    from robot_server_process import server_process

    log = tmp_path / "robot.log"
    args = ("--robot", "kinematic_robot:make_logging_robot", "--robot-arg", f"log={json.dumps(str(log))}",
            "--token", TOKEN, "--watchdog", "5")
    with server_process(*args, preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN)) as (process, address):
        remote = RemoteRobot(address, token=TOKEN, timeout=2.0)
        remote.command_twist(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
        process.send_signal(signal.SIGHUP)
        remote.command_twist(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))  # still serving
        assert process.poll() is None
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=5) == 0
        remote.close()
    lines = log.read_text().split()
    assert "stop" in lines and lines.index("stop") < lines.index("close")


# --- the client does not trust its server ----------------------------------------------------------------

GOOD_STATE = {"position": [0.0, 0.0, 0.03], "quaternion": [1.0, 0.0, 0.0, 0.0], "linear_velocity": [0.0] * 3,
              "angular_velocity": [0.0] * 3, "force": [0.0] * 3, "torque": [0.0] * 3, "time": 1.0, "extras": {}}
GOOD_HELLO = {"protocol": 1, "control_period": 0.005, "watchdog": 0.25, "robot": "Fake", "extensions": []}


class FakeServer:
    """A scripted server on loopback for one client: ``answer(request)`` gives the result (or a whole reply with
    ``"reply"``, or raw bytes to trickle with ``"trickle"``); stops after ``lifetime`` seconds."""

    def __init__(self, answer, lifetime=4.0):
        import threading

        self.answer = answer
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(lifetime)
        self.address = self.listener.getsockname()[:2]
        self.lifetime = lifetime
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        end = time.monotonic() + self.lifetime
        try:
            sock, _ = self.listener.accept()
        except OSError:
            return
        sock.settimeout(0.2)
        with sock:
            while time.monotonic() < end and not self.stopping.is_set():
                try:
                    request = read_reply(sock)  # the same framing both ways
                except OSError:
                    return
                if request is None:
                    if time.monotonic() < end:
                        continue
                    return
                answer = self.answer(request)
                if isinstance(answer, dict) and "trickle" in answer:
                    for byte in answer["trickle"]:
                        if time.monotonic() > end or self.stopping.is_set():
                            return
                        try:
                            sock.sendall(bytes([byte]))
                        except OSError:
                            return
                        time.sleep(0.02)
                    continue
                reply = answer["reply"] if isinstance(answer, dict) and "reply" in answer else {
                    "v": 1, "id": request["id"], "ok": True, "result": answer}
                try:
                    sock.sendall(raw(json.dumps(reply).encode()))
                except OSError:
                    return

    def close(self):
        self.stopping.set()
        self.listener.close()
        self.thread.join(timeout=self.lifetime + 1)


def fake(answers):
    def answer(request):
        if callable(answers):
            return answers(request)
        return answers.get(request["op"], GOOD_HELLO if request["op"] == "hello" else {"state": GOOD_STATE})
    return FakeServer(answer)


def test_client_has_one_deadline_for_a_trickled_reply():
    from peg_envs.robots.remote import RobotConnectionError

    reply = raw(json.dumps({"v": 1, "id": 2, "ok": True, "result": {"state": GOOD_STATE}}).encode())
    server = fake(lambda request: GOOD_HELLO if request["op"] == "hello" else {"trickle": reply})
    try:
        remote = RemoteRobot(server.address, timeout=0.5)
        start = time.monotonic()
        with pytest.raises(RobotConnectionError, match="in time"):
            remote.read_state()  # a byte each 20 ms: each read is quick, the whole reply takes seconds
        assert time.monotonic() - start < 1.0
    finally:
        server.close()


@pytest.mark.parametrize(
    "hello",
    [{**GOOD_HELLO, "control_period": 0}, {**GOOD_HELLO, "control_period": -1}, {**GOOD_HELLO, "control_period": "5"},
     {**GOOD_HELLO, "control_period": 1e300}, {**GOOD_HELLO, "watchdog": 0}, {**GOOD_HELLO, "extensions": "tare"},
     {**GOOD_HELLO, "robot": 7}, {k: v for k, v in GOOD_HELLO.items() if k != "control_period"}],
    ids=["period-0", "period-negative", "period-string", "period-huge", "watchdog-0", "extensions-string", "robot-int",
         "period-missing"],
)
def test_client_refuses_a_bad_hello(hello):
    from peg_envs.robots.remote import BadServerError

    server = fake({"hello": hello})
    try:
        with pytest.raises(BadServerError, match="hello"):
            RemoteRobot(server.address, timeout=1.0)
    finally:
        server.close()


@pytest.mark.parametrize(
    "result",
    [{}, {"state": None}, {"state": {**GOOD_STATE, "position": [0.0, 0.0]}}, {"state": {**GOOD_STATE, "force": ["1", 0, 0]}},
     {"state": {**GOOD_STATE, "time": "now"}}, {"state": {**GOOD_STATE, "torque": [True, 0, 0]}},
     {"state": {k: v for k, v in GOOD_STATE.items() if k != "quaternion"}}, {"state": {**GOOD_STATE, "extras": []}},
     {"reply": {"v": 1, "id": 2, "ok": True}}, {"reply": {"v": 1, "id": 2, "ok": False, "error": "no"}},
     {"reply": {"v": 1, "id": 2, "ok": "yes", "result": {"state": GOOD_STATE}}},
     {"reply": {"v": 2, "id": 2, "ok": True, "result": {"state": GOOD_STATE}}}],
    ids=["no-state", "state-null", "short-position", "string-force", "string-time", "bool-torque", "no-quaternion",
         "extras-list", "no-result", "error-string", "ok-string", "version-2"],
)
def test_client_refuses_a_bad_state_with_one_exception_type(result):
    from peg_envs.robots.remote import BadServerError

    server = fake({"read_state": result})
    try:
        remote = RemoteRobot(server.address, timeout=1.0)
        with pytest.raises(BadServerError):
            remote.read_state()
    finally:
        server.close()


def test_client_refuses_a_frozen_robot_clock():
    from peg_envs.robots.remote import BadServerError

    server = fake({})  # every state at time 1.0
    try:
        remote = RemoteRobot(server.address, timeout=1.0)
        remote.command_twist(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
        with pytest.raises(BadServerError, match="clock did not advance"):
            remote.command_twist(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
    finally:
        server.close()


class FrozenRobot(KinematicRobot):
    """A robot whose clock and position never move: a primitive would run forever on the robot's clock."""

    def command_twist(self, twist):
        self.twist = np.asarray(twist, dtype=float).copy()
        return self.read_state()


def test_env_step_returns_on_a_frozen_robot_clock():
    import threading

    from peg_envs.real import PegRealEnv
    from peg_envs.robots.remote import BadServerError

    with serve(FrozenRobot(), watchdog=1.0) as server:
        env = PegRealEnv(server.address, token=TOKEN, timeout=1.0)
        outcome: list = []

        def step():
            try:
                env.reset(seed=0)
                outcome.append(env.step((0, np.array([0.0, 0.0, -1.0, 5.0, 0.0, 0.0, 0.0, 5.0, 0.0]))))
            except Exception as error:  # the test asserts on its type below
                outcome.append(error)

        thread = threading.Thread(target=step, daemon=True)
        thread.start()
        thread.join(timeout=5.0)
        assert outcome, "env.step did not return within 5 s"
        assert isinstance(outcome[0], BadServerError), outcome[0]


def test_client_ends_a_long_motion_on_its_own_clock():
    from peg_envs.robots.base import RobotFault

    robot = KinematicRobot()
    with serve(robot, watchdog=1.0) as server:
        remote = RemoteRobot(server.address, token=TOKEN, timeout=1.0, max_motion_time=0.2)
        start = time.monotonic()
        with pytest.raises(RobotFault, match="client's clock"):
            while time.monotonic() - start < 2.0:
                remote.command_twist(np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]))
        assert time.monotonic() - start < 0.5 and robot.stops >= 1
        remote.close()


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_client_refuses_non_positive_timeouts(value):
    with pytest.raises(ValueError, match="timeout"):
        RemoteRobot(("127.0.0.1", 9), timeout=value)


# --- the workspace holds for an arm that keeps its last twist until the watchdog stops it -------------------


class PersistentTwistRobot(KinematicRobot):
    """A point that keeps moving with its last twist in real time (as a UR ``speedL`` does) until ``stop``, then
    brakes at ``deceleration`` to rest in a straight line."""

    def __init__(self, deceleration=0.5, **kwargs):
        super().__init__(**kwargs)
        self.deceleration = deceleration
        self._since = time.monotonic()
        self._braking_from: float | None = None

    def _advance(self):
        now = time.monotonic()
        linear = self.twist[:3]
        speed = float(np.linalg.norm(linear))
        if self._braking_from is None or speed == 0.0:
            self.position = self.position + linear * (now - self._since)
        else:  # braking since the last advance: v(t) = v0 (1 - a t / |v0|) until rest
            t = min(now - self._since, speed / self.deceleration)
            self.position = self.position + linear * (t - self.deceleration * t * t / (2.0 * speed))
            self.twist = self.twist * max(0.0, 1.0 - self.deceleration * t / speed)
        self._since = now

    def read_state(self):
        self._advance()
        return super().read_state()

    def command_twist(self, twist):
        self._advance()
        self._braking_from = None
        self.twist = np.asarray(twist, dtype=float).copy()
        self.time += self.control_period
        time.sleep(self.control_period)  # one control period, as speedL with initPeriod / waitPeriod
        return self.read_state()

    def stop(self):
        self._advance()
        self._braking_from = time.monotonic()
        self.stops += 1
        return self.read_state()


WORKSPACE_LOW, WORKSPACE_HIGH = np.array([-0.1, -0.1, 0.0]), np.array([0.05, 0.1, 0.1])
DIRECTIONS = {"+x": [1.0, 0.0, 0.0], "-y": [0.0, -1.0, 0.0], "+z": [0.0, 0.0, 1.0], "-z": [0.0, 0.0, -1.0],
              "+x+y": [1.0, 1.0, 0.0], "-x-y+z": [-1.0, -1.0, 1.0]}


def _distance_to_wall(position, direction):
    """Path length (m) from ``position`` along the unit ``direction`` to the workspace's boundary."""
    ahead = np.where(direction > 0, (WORKSPACE_HIGH - position) / np.where(direction > 0, direction, 1.0),
                     np.where(direction < 0, (WORKSPACE_LOW - position) / np.where(direction < 0, direction, 1.0), np.inf))
    return float(ahead.min())


@pytest.mark.parametrize(("heading", "silent_at"), [("+x", d) for d in (0.0, 0.002, 0.004, 0.008, 0.012, 0.02)]
                         + [(h, d) for h in DIRECTIONS if h != "+x" for d in (0.0, 0.004)])
def test_a_silent_client_leaves_a_persistent_twist_arm_within_1mm_of_the_workspace(heading, silent_at):
    """The client drives at the speed limit towards a wall, a floor or a corner of the workspace and goes silent
    ``silent_at`` m (path length) before it (or is refused first); the watchdog then stops the arm, which brakes: it
    must end within 1 mm of the workspace on every axis."""
    from peg_envs.robots.base import RobotFault
    from peg_envs.robots.safety import SafetyRobot

    direction = np.array(DIRECTIONS[heading]) / np.linalg.norm(DIRECTIONS[heading])
    robot = PersistentTwistRobot(position=[0.0, 0.0, 0.03], control_period=0.005)
    watchdog, latency = 0.1, 0.1  # generous latency: a loaded 2-core machine wakes the watchdog late
    safe = SafetyRobot(robot, workspace_low=WORKSPACE_LOW, workspace_high=WORKSPACE_HIGH, max_linear_speed=0.05,
                       stop_horizon=watchdog + latency, stop_deceleration=0.5)
    with serve(safe, watchdog=watchdog) as server:
        remote = RemoteRobot(server.address, token=TOKEN, timeout=2.0)
        try:
            deadline = time.monotonic() + 4.0
            while time.monotonic() < deadline:
                state = remote.command_twist(np.concatenate([0.05 * direction, np.zeros(3)]))
                if _distance_to_wall(state.position, direction) <= silent_at:
                    break
        except RobotFault:
            pass  # refused: the stop path would have left the workspace
        time.sleep(watchdog + latency + 0.2)  # silent: the watchdog stops the arm, which brakes to rest
        final = robot.read_state().position
        remote.close()
    assert robot.stops >= 1
    outside = float(np.maximum(np.maximum(WORKSPACE_LOW - final, final - WORKSPACE_HIGH), 0.0).max())
    assert outside <= 1e-3, f"heading {heading}: the tool ended {1e3 * outside:.1f} mm outside the workspace"
