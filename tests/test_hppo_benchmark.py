"""benchmarks/hppo_benchmark.py runs to the end in its --quick mode (the Platform part only where gym_platform is)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_quick_mode_writes_every_file(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    result = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "hppo_benchmark.py"), "--quick", "--out", str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "speed: HPPO / PPO:" in result.stdout and "peg: hppo" in result.stdout
    assert (tmp_path / "peg.csv").is_file() and (tmp_path / "speed.csv").is_file()
    assert "platform: skipped" in result.stdout or (tmp_path / "platform.csv").is_file()
