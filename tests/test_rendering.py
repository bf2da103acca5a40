"""Rendering checks (tests/render_checks.py), run in a subprocess with ``MUJOCO_GL=egl``.

mujoco chooses its OpenGL backend when it is first imported; in a test run other tests have imported it without
``MUJOCO_GL``, so the checks run in a fresh interpreter, as a user sets the variable before starting Python.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def test_render_checks():
    checks = Path(__file__).with_name("render_checks.py")
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(checks)],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-3000:]
    assert " passed" in result.stdout and "skipped" not in result.stdout, result.stdout[-3000:]
