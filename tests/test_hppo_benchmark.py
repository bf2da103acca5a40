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


def test_report_draws_every_seeds_csv_into_one_figure(tmp_path, monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location("hppo_benchmark", REPO / "benchmarks" / "hppo_benchmark.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    header = ["algo", "setting", "seed", "env_steps", "seconds", "mean_return", "success_rate"]
    module.write_rows(tmp_path / "peg.csv", header, [("hppo", "equal_steps 1 envs", 0, 64, 1.0, 2.0, 0.5)])
    module.write_rows(tmp_path / "peg_seeds1-1.csv", header, [("hppo", "equal_steps 1 envs", 1, 64, 1.5, 3.0, 0.25),
                                                                ("hppo", "equal_time 4 envs", 1, 80, 3.0, 1.0, 0.0)])
    drawn: dict[str, list] = {}
    monkeypatch.setattr(module, "plot_curves", lambda path, rows, *args: drawn.setdefault(path.name, rows))
    module.report(tmp_path)
    assert sorted(drawn) == ["peg_curves_steps.png", "peg_curves_time.png"]  # no platform CSV: no platform figure
    assert sorted(row[2] for row in drawn["peg_curves_steps.png"]) == ["0", "1"]
    assert [row[2] for row in drawn["peg_curves_time.png"]] == ["1"]
