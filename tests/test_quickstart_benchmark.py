"""benchmarks/quickstart.py runs the README's rl_zoo3 command, evaluates its model, resumes, and reports."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "benchmarks" / "quickstart.py"


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_runs_the_readme_command_evaluates_and_resumes(tmp_path):
    results = tmp_path / "results"
    run_dir = results / "logs" / "quickstart" / "seed3" / "tsmpdqn" / "PegSquare-v0_1"
    run_dir.mkdir(parents=True)
    (run_dir / "partial.txt").write_text("a killed run's folder")  # must not push RL Zoo to PegSquare-v0_2
    args = ("--seeds", "3", "--primitives", "250", "--trials", "2", "--results-dir", str(results))

    first = run(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stdout + first.stderr
    model = run_dir / "PegSquare-v0.zip"
    assert model.is_file() and not (run_dir / "partial.txt").exists()
    assert not (run_dir.parent / "PegSquare-v0_2").exists()
    zoo_args = dict(yaml.unsafe_load((run_dir / "PegSquare-v0" / "args.yml").read_text()))  # RL Zoo's OrderedDict
    assert zoo_args["algo"] == "tsmpdqn" and zoo_args["env"] == "PegSquare-v0"
    assert zoo_args["seed"] == 3 and zoo_args["n_timesteps"] == 250 and zoo_args["num_threads"] == 1
    assert zoo_args["hyperparams"] is None and zoo_args["env_kwargs"] is None  # the shipped file as it is

    rows = (results / "quickstart.csv").read_text().splitlines()
    assert rows[0] == "seed,primitives,trials,success_rate,mean_primitives,train_wall_s"
    seed, primitives, trials, rate = rows[1].split(",")[:4]
    assert (seed, primitives, trials) == ("3", "250", "2") and 0.0 <= float(rate) <= 1.0
    page = (results / "quickstart.md").read_text()
    assert "--seed S" in page and "| 3 |" in page and "over 1 seed:" in page

    stamp = model.stat().st_mtime_ns
    second = run(*args, cwd=tmp_path)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "seed 3: row exists, skipped" in second.stdout
    assert model.stat().st_mtime_ns == stamp and len((results / "quickstart.csv").read_text().splitlines()) == 2


def test_report_states_mean_and_std_over_seeds(tmp_path):
    (tmp_path / "quickstart.csv").write_text("seed,primitives,trials,success_rate,mean_primitives,train_wall_s\n"
                                             "1,30000,100,1.0000,7.10,500.0\n0,30000,100,0.9700,8.06,510.0\n")
    result = run("--report", "--results-dir", str(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    page = (tmp_path / "quickstart.md").read_text()
    assert "Mean ± std over 2 seeds: 98.5 ± 2.1%." in page
    assert page.index("| 0 | 97.0 | 8.06 |") < page.index("| 1 | 100.0 | 7.10 |")
    assert "-n 30000" in page and "seeds 20000-20099" in page


def test_refuses_a_budget_below_one(tmp_path):
    result = run("--primitives", "0", "--results-dir", str(tmp_path), cwd=tmp_path)
    assert result.returncode == 2 and "--primitives and --trials must be at least 1" in result.stderr
    assert not (tmp_path / "quickstart.csv").exists()
