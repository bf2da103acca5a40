"""How late the server's watchdog stops a moving robot, whatever the client does after its last command.

The server runs in a separate process (``python -m peg_envs.robots.server``), as beside a real arm, serving
a robot that timestamps (monotonic clock, in the server process) the return of every ``command_twist`` and
the first ``stop`` after it. For each scenario a client sends one moving ``command_twist`` and then
misbehaves; the latency is stop time minus command return time, and the margin is the latency minus the
watchdog period. Scenarios:

* ``silent``: nothing more;
* ``not_reading``: a flood of requests whose replies the client never reads (its receive buffer is 4 KiB),
  so the server's replies back up (a server that blocked on the send would stop only after its 5 s send timeout);
* ``half_frame``: half a request, then nothing;
* ``garbage``: malformed frames, one every millisecond;
* ``reads_only``: ``read_state`` requests, one every millisecond (only ``command_twist`` re-arms the watchdog);
* ``loaded``: the logged-in client sends the most expensive frame the server accepts, back to back (a string of
  escaped quotes filling ``--max-message-bytes``, then more brackets than the depth limit, so that the depth
  check scans it all), while strangers send 1 KiB frames of the same shape before login. This is the heaviest
  load a second client can add: the server admits one holder, and any other connection, token or not, may send
  at most 1 KiB before it is logged in (and is closed as ``busy`` when it logs in while the robot is held).

    python benchmarks/watchdog_latency.py [--trials 10] [--watchdog 0.25] [--max-message-bytes 65536]

The server runs with ``--auth-lockout 0``: every connection comes from 127.0.0.1, and a lockout of that host
would refuse the next trial's client; the strangers' frames are still decoded and counted.

The stated guarantee (docs/guide/real_robot.md) is a margin of at most 50 ms; the guide gives the margins this
script measured.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from peg_envs.robots.base import Robot, ToolState

TWIST = [0.001, 0.0, -0.001, 0.0, 0.0, 0.001]
SCENARIOS = ("silent", "not_reading", "half_frame", "garbage", "reads_only", "loaded")
#: the stated guarantee: the watchdog stops the robot at most this long after its period (s)
GUARANTEE = 0.050


class StampingRobot(Robot):
    """A point integrating the twist; appends ``stop - last command`` (s) to ``log`` at the first stop after a command.

    :param log: file the latencies are appended to, one per line
    :param control_period: seconds one command lasts (s)
    """

    def __init__(self, log: str, control_period: float = 0.002) -> None:
        self.log = log
        self.control_period = control_period
        self.position = np.zeros(3)
        self._commanded_at: float | None = None

    def _state(self) -> ToolState:
        zero = np.zeros(3)
        return ToolState(self.position.copy(), np.array([1.0, 0, 0, 0]), zero, zero, zero, zero, 0.0)

    def read_state(self) -> ToolState:
        return self._state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self.position = self.position + np.asarray(twist[:3]) * self.control_period
        self._commanded_at = time.monotonic()
        return self._state()

    def stop(self) -> ToolState:
        if self._commanded_at is not None:
            latency = time.monotonic() - self._commanded_at
            self._commanded_at = None
            with open(self.log, "a") as handle:
                handle.write(f"{latency!r}\n")
        return self._state()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self.position = np.asarray(position, dtype=float)
        return self._state()


def make_robot(log: str) -> StampingRobot:
    return StampingRobot(log)


def frame(message: dict) -> bytes:
    payload = json.dumps(message).encode()
    return struct.pack("!I", len(payload)) + payload


def request(op: str, request_id: int, args: dict | None = None) -> bytes:
    return frame({"v": 1, "id": request_id, "op": op, "token": None, "args": args or {}})


def read_reply(sock: socket.socket) -> dict:
    header = b""
    while len(header) < 4:
        header += sock.recv(4 - len(header))
    (length,) = struct.unpack("!I", header)
    payload = b""
    while len(payload) < length:
        payload += sock.recv(length - len(payload))
    return json.loads(payload)


def connect(address: tuple[str, int], rcvbuf: int | None = None) -> socket.socket:
    """A logged-in connection (retrying while the previous trial's connection is still being reaped)."""
    for _ in range(100):
        sock = socket.socket()
        if rcvbuf is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        sock.settimeout(5.0)
        sock.connect(address)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.sendall(request("hello", 0))
        if read_reply(sock).get("ok"):
            return sock
        sock.close()
        time.sleep(0.05)
    raise RuntimeError("the server stayed busy")


def worst_frame(size: int) -> bytes:
    """A frame of ``size`` bytes (header included) that the depth check must scan to its end: an unclosed string
    of escaped quotes, then more opening brackets than the depth limit allows."""
    head = b'{"v":1,"id":5,"op":"read_state","token":null,"s":"'
    tail = b"[" * 40
    payload = head + b'\\"' * ((size - 4 - len(head) - len(tail)) // 2) + tail
    return struct.pack("!I", len(payload)) + payload


def stranger(address: tuple[str, int]) -> None:
    """One connection that sends a 1 KiB frame of the worst shape before login, and leaves."""
    try:
        with socket.create_connection(address, timeout=1.0) as sock:
            sock.sendall(worst_frame(1024))
    except OSError:
        pass


def trial(address: tuple[str, int], scenario: str, watchdog: float, max_message_bytes: int = 65536) -> None:
    sock = connect(address, rcvbuf=4096 if scenario == "not_reading" else None)
    try:
        command = request("command_twist", 1, {"twist": TWIST})
        until = time.monotonic() + watchdog + 0.3
        if scenario == "not_reading":
            blob = command + request("read_state", 2) * 20_000
            sock.setblocking(False)
            sent = 0
            while sent < len(blob) and time.monotonic() < until:
                try:
                    sent += sock.send(blob[sent : sent + 65536])
                except BlockingIOError:
                    time.sleep(0.001)
        else:
            sock.sendall(command)
            read_reply(sock)
        if scenario == "half_frame":
            sock.sendall(request("read_state", 2)[:20])
        elif scenario == "loaded":
            heavy = worst_frame(max_message_bytes)
            while time.monotonic() < until:
                sock.sendall(heavy)
                read_reply(sock)
                stranger(address)
        elif scenario in ("garbage", "reads_only"):
            data = struct.pack("!I", 9) + b"not json!" if scenario == "garbage" else request("read_state", 3)
            while time.monotonic() < until:
                sock.sendall(data)
                read_reply(sock)
                time.sleep(0.001)
        while time.monotonic() < until:
            time.sleep(0.01)
    finally:
        sock.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=10, help="trials per scenario")
    parser.add_argument("--watchdog", type=float, default=0.25, help="the server's watchdog period (s)")
    parser.add_argument("--max-message-bytes", type=int, default=65536, help="the server's largest request (bytes)")
    args = parser.parse_args()
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here), str(here.parent), os.environ.get("PYTHONPATH", "")])}
    with tempfile.TemporaryDirectory() as directory:
        log = Path(directory) / "latency.log"
        server = subprocess.Popen(
            [sys.executable, "-m", "peg_envs.robots.server", "--robot", "watchdog_latency:make_robot", "--robot-arg",
             f"log={log}", "--port", "0", "--watchdog", str(args.watchdog), "--auth-lockout", "0",
             "--max-message-bytes", str(args.max_message_bytes)],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        results: dict[str, list[float]] = {}
        try:
            assert server.stdout is not None  # Popen(stdout=PIPE)
            line = server.stdout.readline()
            host, port = line.rsplit(" on ", 1)[1].split()[0].rsplit(":", 1)
            for scenario in SCENARIOS:
                latencies = []
                for _ in range(args.trials):
                    log.write_text("")
                    trial((host, int(port)), scenario, args.watchdog, args.max_message_bytes)
                    time.sleep(0.05)
                    values = [float(text) for text in log.read_text().split()]
                    latencies.append(values[0] if values else float("inf"))
                results[scenario] = latencies
        finally:
            server.terminate()
            server.wait(timeout=10)
    print(f"watchdog {args.watchdog * 1e3:.0f} ms; margin = stop latency - watchdog, over {args.trials} trials each")
    worst = 0.0
    for scenario, latencies in results.items():
        margin = (np.array(latencies) - args.watchdog) * 1e3
        worst = max(worst, float(margin.max()))
        print(f"{scenario:>12}: margin median {np.median(margin):6.1f} ms   p95 {np.percentile(margin, 95):6.1f} ms"
              f"   max {margin.max():6.1f} ms")
    verdict = "holds" if worst <= GUARANTEE * 1e3 else "MISSED"
    print(f"worst margin {worst:.1f} ms over all scenarios, against the guarantee of {GUARANTEE * 1e3:.0f} ms: {verdict}")


if __name__ == "__main__":
    main()
