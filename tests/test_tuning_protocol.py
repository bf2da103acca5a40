"""benchmarks/tuning_protocol.py: every method gets the same search, and the velocity baseline the table's robot time."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)
    spec.loader.exec_module(module)
    return module


# the script imports paper_table (and through it sb3_hybrid.zoo and yaml): not a torch-free test (.ci/torch_free_tests.py)
protocol = _load("tuning_protocol")


def _commands(*argv: str) -> dict[str, list[str]]:
    commands = protocol.commands(protocol.build_parser().parse_args(["--dry-run", *argv]))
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
    assert reference[reference.index("--n-trials") + 1] == "3"
    for algo, cmd in commands.items():
        assert shared(cmd) == reference, algo
        assert cmd[cmd.index("--seed") + 1] == "100"
    for algo in ("tsmpdqn", "mpdqn", "dqn"):
        assert commands[algo][commands[algo].index("-n") + 1] == "4000"


def test_velocity_budget_is_the_tables_robot_time():
    sac = _commands("--primitives", "30000", "--methods", "continuous")["sac"]
    steps = int(sac[sac.index("-n") + 1])
    table = protocol.table
    settings = table.Settings(REPO / "results", 30_000, 100, 2_500, 20, 2_500, 7_500)
    assert steps == settings.steps(table.METHODS["continuous"], 30_000)
    # the measured 2.55 s primitive in 0.3 s steps, not the 5 s a primitive may take at most
    assert steps == 255_000


def test_evaluation_seeds_are_refused():
    with pytest.raises(SystemExit, match="--seed 3 is a paper-table evaluation seed"):
        _commands("--seed", "3")
