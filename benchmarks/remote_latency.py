"""Round-trip latency of RemoteRobot.command_twist over loopback, against a direct in-process call.

The server runs in a separate process (``python -m peg_envs.robots.server``), as it would beside a real
arm, serving a robot that does almost no work, so the figure is the price of the bridge itself.

    python benchmarks/remote_latency.py [--calls 5000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from peg_envs.robots.base import Robot, ToolState
from peg_envs.robots.remote import RemoteRobot

TWIST = np.array([0.001, 0.0, -0.001, 0.0, 0.0, 0.001])


class IntegratorRobot(Robot):
    """A point integrating the twist: the cheapest robot that still returns a fresh state."""

    def __init__(self) -> None:
        self.position = np.zeros(3)
        self.time = 0.0

    def _state(self, twist: np.ndarray) -> ToolState:
        zero = np.zeros(3)
        return ToolState(self.position.copy(), np.array([1.0, 0, 0, 0]), twist[:3], twist[3:], zero, zero, self.time)

    def read_state(self) -> ToolState:
        return self._state(np.zeros(6))

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self.position = self.position + np.asarray(twist[:3]) * self.control_period
        self.time += self.control_period
        return self._state(np.asarray(twist, dtype=float))

    def stop(self) -> ToolState:
        return self.read_state()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self.position = np.asarray(position, dtype=float)
        return self.read_state()


def make_robot() -> IntegratorRobot:
    return IntegratorRobot()


def timings(robot: Robot, calls: int) -> np.ndarray:
    samples = np.empty(calls)
    for index in range(calls):
        start = time.perf_counter()
        robot.command_twist(TWIST)
        samples[index] = time.perf_counter() - start
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=5000, help="timed command_twist calls per measurement")
    args = parser.parse_args()
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here), str(here.parent), os.environ.get("PYTHONPATH", "")])}
    server = subprocess.Popen(
        [sys.executable, "-m", "peg_envs.robots.server", "--robot", "remote_latency:make_robot", "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert server.stdout is not None  # Popen(stdout=PIPE)
        line = server.stdout.readline()
        address = line.rsplit(" on ", 1)[1].split()[0]
        remote = RemoteRobot(address)
        timings(remote, 200)  # warm-up
        remote_s = timings(remote, args.calls)
        remote.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    local = IntegratorRobot()
    timings(local, 200)
    local_s = timings(local, args.calls)
    for name, samples in (("direct in-process", local_s), ("remote over loopback", remote_s)):
        print(f"{name:>22}: median {np.median(samples) * 1e6:8.1f} us   p95 {np.percentile(samples, 95) * 1e6:8.1f} us")
    print(f"{'ratio remote / direct':>22}: median {np.median(remote_s) / np.median(local_s):8.1f} x")
    print(f"control period 5 ms leaves {1 - np.percentile(remote_s, 95) / 0.005:.1%} of each period after the p95 round trip")


if __name__ == "__main__":
    main()
