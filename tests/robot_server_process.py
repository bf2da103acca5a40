"""Start ``peg-robot-server`` in a subprocess on a free loopback port, for tests; always stopped afterwards."""

from __future__ import annotations

import contextlib
import os
import selectors
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


@contextlib.contextmanager
def server_process(*args: str, env: dict[str, str] | None = None, start_timeout: float = 30.0) -> Iterator[tuple]:
    """Yield ``(process, "127.0.0.1:port")`` of a server started with ``--port 0`` and ``args``."""
    path = os.pathsep.join([str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")])
    process = subprocess.Popen(
        [sys.executable, "-m", "peg_envs.robots.server", "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **(env or {}), "PYTHONPATH": path},
    )
    try:
        with selectors.DefaultSelector() as selector:
            selector.register(process.stdout, selectors.EVENT_READ)
            deadline = time.monotonic() + start_timeout
            line = ""
            while not line and time.monotonic() < deadline and process.poll() is None:
                if selector.select(timeout=0.2):
                    line = process.stdout.readline()
        if " on " not in line:
            process.kill()
            raise RuntimeError(f"server did not start: {line!r} {process.stderr.read()}")
        yield process, line.rsplit(" on ", 1)[1].split()[0]
    finally:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        process.stdout.close()
        process.stderr.close()
