"""Fuzz ``peg-robot-server`` (a separate process, loopback only) with random and adversarial frames, stalled,
slow and non-reading clients and connection churn; afterwards it must serve a good client, its memory must not
have grown beyond :data:`MEMORY_BOUND`, and no reply may carry a traceback.

Bounded in count (:data:`FRAMES`) and time (:data:`BUDGET` seconds for the frame phase), seeded, so a failure
replays. The frames include escaped-quote strings that the depth check must scan to their end and tokens and
strings with lone surrogates. A second test turns it around: a scripted server answers a
:class:`~peg_envs.robots.remote.RemoteRobot` with trickled, malformed, ill-shaped and frozen-clock replies, and
the client must raise only its documented exceptions, each request within its deadline (:data:`CLIENT_REQUESTS`,
:data:`CLIENT_BUDGET`).
"""

from __future__ import annotations

import json
import random
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
from robot_server_process import server_process

from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import RemoteRobot, RemoteRobotError, RobotConnectionError

TOKEN = "fuzz-test-token-4b7e1f"
FRAMES = 5000
BUDGET = 6.0  # s for the frame phase; it stops early when the budget is spent
#: largest growth of the server's resident memory over the whole fuzz run (bytes)
MEMORY_BOUND = 8 * 2**20
CODES = {"bad_message", "too_large", "bad_version", "unauthorized", "unknown_op", "out_of_range", "busy", "timeout",
         "unsupported", "fault", "internal"}
OPS = ["hello", "read_state", "command_twist", "stop", "move_to", "tare", "reset_fault", "configure", "nope", "", "x" * 300]
SERVER = ("--robot", "kinematic_robot:make_kinematic_robot", "--token", TOKEN, "--watchdog", "0.1",
          "--login-timeout", "0.5", "--idle-timeout", "1.5", "--send-timeout", "0.5", "--auth-lockout", "0",
          "--max-message-bytes", "8192")


def rss(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


def frame(payload: bytes) -> bytes:
    return struct.pack("!I", len(payload)) + payload


def random_json(rng: random.Random, depth: int = 0):
    kind = rng.randrange(9 if depth < 6 else 5)
    if kind == 0:
        return rng.choice([0, 1, -1, 2**63, -(2**70), 1.5, 1e308, -0.0])
    if kind == 1:
        return "".join(rng.choice('ab"\\[]{}\u00e9\u2603\x00') for _ in range(rng.randrange(12)))
    if kind == 2:
        return rng.choice([True, False, None])
    if kind in (3, 4):
        return rng.uniform(-1e3, 1e3)
    if kind in (5, 6):
        return [random_json(rng, depth + 1) for _ in range(rng.randrange(5))]
    return {rng.choice(["v", "id", "op", "token", "args", "twist", "k"]): random_json(rng, depth + 1)
            for _ in range(rng.randrange(5))}


def adversarial(rng: random.Random, authenticated: bool) -> bytes:
    """One frame (header included) of a random kind."""
    token = TOKEN if authenticated or rng.random() < 0.3 else rng.choice(
        [None, "", "guess", 7, TOKEN + "x", "\ud800", TOKEN[:-1] + "\udfff"])
    kind = rng.randrange(15)
    if kind == 0:
        return frame(bytes(rng.randrange(256) for _ in range(rng.randrange(200))))
    if kind == 1:
        n = rng.choice([40, 500, 3000])
        return frame(b"[" * n + b"]" * rng.choice([0, n]))
    if kind == 2:
        return frame(b'{"v":1,"id":1,"op":"stop","token":"' + TOKEN.encode() + b'","args":{"x":'
                     + rng.choice([b"NaN", b"Infinity", b"-1e999", b"9" * 500, b"1e400"]) + b"}}")
    if kind == 3:
        return frame(json.dumps(random_json(rng)).encode())
    if kind == 4:
        return struct.pack("!I", rng.choice([2**32 - 1, 10**7, 70_000])) + b"x" * rng.randrange(100)
    if kind == 5:  # a valid envelope with hostile fields
        message = {"v": rng.choice([1, 1.0, True, "1", 2, None]), "id": rng.choice([1, 1.0, True, "1", None, 2**62]),
                   "op": rng.choice(OPS), "token": token, "args": random_json(rng)}
        return frame(json.dumps(message).encode())
    if kind == 6:  # wrong-size or non-finite twists, far moves
        twist = [rng.choice([0.0, 0.01, -0.01, 5.0, 1e308]) for _ in range(rng.choice([5, 6, 7]))]
        return frame(json.dumps({"v": 1, "id": 3, "op": "command_twist", "token": token, "args": {"twist": twist}}).encode())
    if kind == 7:
        args = {"position": [rng.uniform(-1, 1) for _ in range(3)], "quaternion": [1.0, 0.0, 0.0, rng.choice([0.0, 1.0])]}
        return frame(json.dumps({"v": 1, "id": 4, "op": "move_to", "token": token, "args": args}).encode())
    if kind == 8:
        args = rng.choice([{"hole_position": [0, 0, 0]}, {"self": 1}, {"hole_position": "x" * 50}, {"a": [[[]]]}])
        return frame(json.dumps({"v": 1, "id": 5, "op": rng.choice(["configure", "tare", "reset_fault"]),
                                 "token": token, "args": args}).encode())
    if kind == 9:  # a valid command: the robot moves, the watchdog must catch it later
        return frame(json.dumps({"v": 1, "id": 6, "op": "command_twist", "token": token,
                                 "args": {"twist": [0.01, 0.0, 0.0, 0.0, 0.0, 0.01]}}).encode())
    if kind == 10:
        return frame(b'{"s":"' + b"[{" * rng.randrange(2000) + b'"}')
    if kind == 12:  # escaped quotes that the depth check must scan to their end, closed or not
        size = rng.choice([200, 900, 6000]) if authenticated else rng.choice([200, 900])
        body = b'\\"' * (size // 2) + rng.choice([b"", b'"'])
        return frame(b'{"v":1,"id":9,"op":"read_state","token":"' + TOKEN.encode() + b'","s":"' + body + b"[" * 40)
    if kind == 13:  # lone surrogates: in the JSON (escaped) and as raw bytes that are not UTF-8
        if rng.random() < 0.5:
            return frame(json.dumps({"v": 1, "id": 10, "op": "\ud800", "token": token, "args": {"s": "\udfff"}}).encode())
        return frame(b'{"v":1,"id":10,"op":"hello","token":"\xed\xa0\x80","args":{}}')
    return frame(json.dumps({"v": 1, "id": 8, "op": "hello", "token": token, "args": {}}).encode())


def read_replies(sock: socket.socket, deadline: float) -> tuple[list[dict], bool]:
    """Replies waiting on ``sock`` until it is quiet for a moment; and whether the server closed it."""
    buffer, replies = b"", []
    sock.settimeout(0.05)
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except TimeoutError:
            if not replies and not buffer:
                continue  # the reply has not come yet
            break
        except OSError:
            return replies, True
        if not chunk:
            closed = True
            break
        buffer += chunk
        while len(buffer) >= 4:
            (length,) = struct.unpack("!I", buffer[:4])
            assert length <= 8192 + 4096, f"reply of {length} bytes"
            if len(buffer) < 4 + length:
                break
            replies.append(json.loads(buffer[4 : 4 + length]))
            buffer = buffer[4 + length :]
        if replies and not buffer:
            return replies, False
    else:
        return replies, False
    return replies, closed


def check_reply(reply: dict) -> None:
    assert reply.get("v") == 1, reply
    if reply.get("ok"):
        assert set(reply) == {"v", "id", "ok", "result"}
        return
    error = reply["error"]
    assert error["code"] in CODES, reply
    assert "Traceback" not in error["message"] and 'File "' not in error["message"], reply
    assert len(error["message"]) <= 300, reply


def closes_connection(reply: dict) -> bool:
    """Whether the server closes the connection after this reply (documented in peg_envs.robots.remote)."""
    error = reply.get("error") or {}
    return error.get("code") in {"too_large", "busy", "timeout"} or error.get("message", "").endswith("closing")


def open_connection(address: tuple[str, int]) -> socket.socket:
    sock = socket.create_connection(address, timeout=2.0)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def test_fuzz_the_robot_server():
    rng = random.Random(14)
    with server_process(*SERVER) as (process, text):
        host, port = text.rsplit(":", 1)
        address = (host, int(port))
        with RemoteRobot(address, token=TOKEN) as remote:  # warm up every code path once before the baseline
            remote.command_twist(np.array([0.01, 0, 0, 0, 0, 0]))
            remote.move_to(np.array([0.0, 0.0, 0.03]), np.array([1.0, 0, 0, 0]))
        time.sleep(0.2)
        baseline = rss(process.pid)

        # --- thousands of random and adversarial frames, logged in and not ----------------------------------
        sent = replies = closes = 0
        start = time.monotonic()
        sock, authenticated = None, False
        while sent < FRAMES and time.monotonic() - start < BUDGET:
            if sock is None:
                sock = open_connection(address)
                authenticated = rng.random() < 0.5
                if authenticated:
                    sock.sendall(frame(json.dumps({"v": 1, "id": 0, "op": "hello", "token": TOKEN, "args": {}}).encode()))
                    got, closed = read_replies(sock, time.monotonic() + 2.0)
                    for reply in got:
                        check_reply(reply)
                    authenticated = bool(got) and got[0]["ok"] and not closed
            data = adversarial(rng, authenticated)
            try:
                sock.sendall(data)
            except OSError:
                sock.close()
                sock, closes = None, closes + 1
                continue
            sent += 1
            got, closed = read_replies(sock, time.monotonic() + 2.0)
            replies += len(got)
            for reply in got:
                check_reply(reply)
            if closed or not got or any(closes_connection(reply) for reply in got):
                sock.close()
                sock, closes = None, closes + 1
        if sock is not None:
            sock.close()
        elapsed = time.monotonic() - start
        assert sent >= 1000, f"only {sent} frames in {elapsed:.1f} s"
        assert replies >= 0.98 * sent  # every frame is answered but those cut short by the client's own close
        assert process.poll() is None

        # --- stalled, slow and non-reading clients, while a good client still gets the robot ----------------
        silent = [open_connection(address) for _ in range(2)]
        half = open_connection(address)
        half.sendall(b"\x00\x00")
        with RemoteRobot(address, token=TOKEN, timeout=2.0) as remote:  # they wait to log in; they do not hold it
            remote.read_state()
        flooder = socket.socket()
        flooder.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        flooder.connect(address)
        flooder.sendall(frame(json.dumps({"v": 1, "id": 0, "op": "hello", "token": TOKEN, "args": {}}).encode()))
        flooder.setblocking(False)
        flood = frame(json.dumps({"v": 1, "id": 1, "op": "read_state", "token": TOKEN, "args": {}}).encode()) * 20_000
        offset, until = 0, time.monotonic() + 1.0
        while offset < len(flood) and time.monotonic() < until:
            try:
                offset += flooder.send(flood[offset : offset + 65536])
            except BlockingIOError:
                time.sleep(0.005)
            except OSError:
                break
        trickle = open_connection(address)
        for byte in frame(b'{"v":1,"id":1,"op":"hello","token":"x","args":{}}')[:20]:
            try:
                trickle.sendall(bytes([byte]))
            except OSError:
                break
            time.sleep(0.03)
        time.sleep(0.8)  # past the login and send timeouts: all of them are dropped
        for sock in (*silent, half, flooder, trickle):
            sock.close()

        # --- connection churn: open and close, some with a reset, some mid-frame --------------------------
        for index in range(300):
            sock = socket.socket()
            sock.connect(address)
            if index % 3 == 0:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close with RST
            elif index % 3 == 1:
                sock.sendall(b"\x00\x00\x00\x40{\"v\":1")
            sock.close()

        # --- afterwards: a good client is served, memory is bounded, nothing crashed --------------------
        deadline = time.monotonic() + 5.0
        while True:  # connections of the churn may still wait to be reaped
            try:
                with RemoteRobot(address, token=TOKEN, timeout=2.0) as remote:
                    state = remote.command_twist(np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]))
                    assert np.isfinite(state.position).all()
                    remote.stop()
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        growth = rss(process.pid) - baseline
        assert growth < MEMORY_BOUND, f"server memory grew by {growth / 2**20:.1f} MiB"
        assert process.poll() is None
        log = process.stderr_path.read_text()
        assert "Traceback" not in log, log[-3000:]
        print(f"fuzz: {sent} frames, {replies} replies, {closes} connections closed in {elapsed:.1f} s; "
              f"memory growth {growth / 2**20:.2f} MiB")


# --- the client against a hostile server -----------------------------------------------------------------

CLIENT_REQUESTS = 400
CLIENT_BUDGET = 5.0  # s
CLIENT_TIMEOUT = 0.3  # s, the client's deadline per request
GOOD_STATE = {"position": [0.0, 0.0, 0.03], "quaternion": [1.0, 0.0, 0.0, 0.0], "linear_velocity": [0.0] * 3,
              "angular_velocity": [0.0] * 3, "force": [0.0] * 3, "torque": [0.0] * 3, "time": 0.0, "extras": {}}
HELLO = {"protocol": 1, "control_period": 0.005, "watchdog": 0.25, "robot": "Fake", "extensions": ["tare"]}


def hostile_reply(rng: random.Random, request: dict, clock: list[float]) -> tuple[bytes, bool]:
    """One reply frame for ``request`` of a random kind, and whether to trickle it a byte at a time."""
    ok = {"v": 1, "id": request.get("id"), "ok": True}
    if request.get("op") == "hello":
        hello = dict(HELLO)
        if rng.random() < 0.2:
            hello[rng.choice(list(HELLO))] = rng.choice([0, -1, "x", None, [], 1e300, "\ud800"])
        return frame(json.dumps({**ok, "result": hello}).encode()), False
    kind = rng.randrange(12)
    state = dict(GOOD_STATE)
    if kind in (0, 1, 2):  # good, frozen, going back
        clock[0] += (0.005, 0.0, -0.01)[kind]
    state["time"] = clock[0]
    if kind == 3:
        return frame(json.dumps({**ok, "result": {"state": state}}).encode()), True
    if kind == 4:
        state[rng.choice(list(GOOD_STATE))] = rng.choice([[0.0], "x", None, [True] * 3, {"a": 1}, [1e308] * 4, -0.0])
    if kind == 5:
        return frame(json.dumps({**ok, "result": rng.choice([[], "x", None, 1, {"state": []}])}).encode()), False
    if kind == 6:
        return frame(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))), False
    if kind == 7:
        return struct.pack("!I", rng.choice([2**32 - 1, 10**7])) + b"{", False
    if kind == 8:
        error = rng.choice([{"code": "fault", "message": "\ud800"}, {"code": "busy", "message": "x"}, "no", None,
                            {"code": 7, "message": []}])
        return frame(json.dumps({"v": 1, "id": request.get("id"), "ok": False, "error": error}).encode()), False
    if kind == 9:
        return frame(json.dumps({**ok, "id": rng.choice([None, -1, "1", True]), "result": {"state": state}}).encode()), False
    if kind == 10:
        return frame(b'{"v":1,"id":' + str(request.get("id")).encode() + b',"ok":true,"result":{"x":"\xed\xa0\x80"}}'), False
    return frame(json.dumps({**ok, "result": {"state": state}}).encode()), False


def serve_hostile(listener: socket.socket, stop: threading.Event) -> None:
    rng = random.Random(31)
    listener.settimeout(0.1)
    while not stop.is_set():
        try:
            sock, _ = listener.accept()
        except OSError:
            continue
        clock = [0.0]
        sock.settimeout(0.1)
        buffer = b""
        with sock:
            while not stop.is_set():
                try:
                    chunk = sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                buffer += chunk
                closed = False
                while len(buffer) >= 4 and len(buffer) >= 4 + struct.unpack("!I", buffer[:4])[0]:
                    length = struct.unpack("!I", buffer[:4])[0]
                    request, buffer = json.loads(buffer[4 : 4 + length]), buffer[4 + length :]
                    if rng.random() < 0.03:
                        closed = True
                        break
                    data, trickle = hostile_reply(rng, request, clock)
                    try:
                        if trickle:  # a byte every 10 ms: each read is quick, the whole reply is late
                            until = time.monotonic() + 2 * CLIENT_TIMEOUT
                            for byte in data:
                                if stop.is_set() or time.monotonic() > until:
                                    break
                                sock.sendall(bytes([byte]))
                                time.sleep(0.01)
                        else:
                            sock.sendall(data)
                    except OSError:
                        closed = True
                        break
                if closed:
                    break


def test_fuzz_the_client():
    rng = random.Random(5)
    listener = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()
    thread = threading.Thread(target=serve_hostile, args=(listener, stop), daemon=True)
    thread.start()
    allowed = (RobotConnectionError, RemoteRobotError, RobotFault)  # BadServerError is a RobotConnectionError
    counts: dict[str, int] = {}
    try:
        address = listener.getsockname()[:2]
        remote, done, start = None, 0, time.monotonic()
        while done < CLIENT_REQUESTS and time.monotonic() - start < CLIENT_BUDGET:
            began = time.monotonic()
            try:
                if remote is None:
                    remote = RemoteRobot(address, timeout=CLIENT_TIMEOUT)
                op = rng.choice(["read_state", "command_twist", "stop", "tare"])
                if op == "command_twist":
                    remote.command_twist(np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]))
                else:
                    getattr(remote, op)()
                counts["ok"] = counts.get("ok", 0) + 1
            except allowed as error:
                counts[type(error).__name__] = counts.get(type(error).__name__, 0) + 1
                if isinstance(error, RobotConnectionError) and remote is not None:
                    remote.close()
                    remote = None
            # one deadline per request (hello included when it reconnects), plus scheduling slack
            assert time.monotonic() - began < 2 * CLIENT_TIMEOUT + 0.5
            done += 1
        if remote is not None:
            remote.close()
        assert done >= 100, f"only {done} requests in {CLIENT_BUDGET} s"
        assert counts.get("BadServerError", 0) > 0 and counts.get("ok", 0) > 0, counts
        print(f"client fuzz: {done} requests: {counts}")
    finally:
        stop.set()
        listener.close()
        thread.join(timeout=2.0)
