"""benchmarks/tuning_protocol.py: every method gets the same search, and the velocity baseline the table's robot time."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "tuning_protocol.py"
TABLE = REPO / "benchmarks" / "paper_table.py"


def _run(script: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=300, cwd=REPO)


def _commands(*args: str) -> dict[str, list[str]]:
    result = _run(SCRIPT, "--dry-run", *args)
    assert result.returncode == 0, result.stderr
    commands = [line.split() for line in result.stdout.splitlines() if "rl_zoo3.train" in line]
    return {cmd[cmd.index("--algo") + 1]: cmd for cmd in commands}


def test_search_is_the_same_for_every_method_but_algorithm_env_and_budget_unit():
    commands = _commands("--primitives", "4000", "--n-trials", "3")
    assert sorted(commands) == ["dqn", "mpdqn", "sac", "tsmpdqn"]
    varying = {"--algo", "--env", "-n", "--study-name"}

    def shared(cmd: list[str]) -> list[str]:
        out, skip = [], False
        for token in cmd:
            if skip:
                skip = False
            elif token in varying:
                skip = True
            else:
                out.append(token)
        return out

    reference = shared(commands["tsmpdqn"])
    assert ["--n-trials", "3"] == reference[reference.index("--n-trials"):reference.index("--n-trials") + 2]
    for algo, cmd in commands.items():
        assert shared(cmd) == reference, algo
        assert cmd[cmd.index("--seed") + 1] == "100"
    for algo in ("tsmpdqn", "mpdqn", "dqn"):
        assert commands[algo][commands[algo].index("-n") + 1] == "4000"


def test_velocity_budget_is_the_tables_robot_time(tmp_path):
    sac = _commands("--primitives", "30000", "--methods", "continuous")["sac"]
    steps = int(sac[sac.index("-n") + 1])
    plan = _run(TABLE, "--dry-run", "--results-dir", str(tmp_path), "--only", "method=continuous")
    assert plan.returncode == 0, plan.stderr
    match = re.search(r"continuous: (\d+) velocity steps", plan.stdout)
    assert match is not None, plan.stdout
    assert steps == int(match.group(1))
    # the measured 2.55 s primitive in 0.3 s steps, not the 5 s a primitive may take at most
    assert steps == 255_000


def test_evaluation_seeds_are_refused():
    result = _run(SCRIPT, "--dry-run", "--seed", "3")
    assert result.returncode != 0
    assert "--seed 3 is a paper-table evaluation seed" in result.stderr
