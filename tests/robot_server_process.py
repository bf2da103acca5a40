"""Start ``peg-robot-server`` in a subprocess on a free loopback port, for tests; always stopped afterwards."""

from __future__ import annotations

import contextlib
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


def _terminal_signals() -> None:
    """In the child: the dispositions of a server started from a terminal. A test run started in the background (or
    under nohup) ignores SIGINT, SIGQUIT or SIGHUP, and the server keeps a signal ignored at start ignored."""
    for name in ("SIGHUP", "SIGINT", "SIGQUIT"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)


@contextlib.contextmanager
def server_process(*args: str, env: dict[str, str] | None = None, start_timeout: float = 30.0,
                   preexec_fn: Callable[[], None] | None = _terminal_signals) -> Iterator[tuple]:
    """Yield ``(process, "127.0.0.1:port")`` of a server started with ``--port 0`` and ``args``.

    The server's stderr goes to a temporary file, ``process.stderr_path``, rather than a pipe: a pipe nobody
    reads fills up after 64 KiB of log lines and would block the server (a fuzz test makes it log a lot).
    """
    path = os.pathsep.join([str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as directory:
        stderr_path = Path(directory) / "stderr.log"
        with open(stderr_path, "w") as stderr:
            process = subprocess.Popen(
                [sys.executable, "-m", "peg_envs.robots.server", "--port", "0", *args],
                stdout=subprocess.PIPE,
                stderr=stderr,
                text=True,
                env={**os.environ, **(env or {}), "PYTHONPATH": path},
                preexec_fn=preexec_fn,
            )
        process.stderr_path = stderr_path  # type: ignore[attr-defined]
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
                process.wait()
                raise RuntimeError(f"server did not start: {line!r} {stderr_path.read_text()}")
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
