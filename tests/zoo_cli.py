"""Run RL Zoo's command line in a subprocess on a tiny budget (helper of the ``test_zoo_*`` modules)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

#: training arguments that keep a CLI run to a few seconds: 100 primitives, learning after 50, no evaluation
TINY = ("-n", "100", "--eval-freq", "-1", "--seed", "0", "-params", "learning_starts:50")

#: Optuna arguments of a 2-trial search on 100 primitives, one evaluation episode, no pruning, no plots
TINY_OPTIMIZE = (
    "-optimize",
    "--n-trials",
    "2",
    "--n-jobs",
    "1",
    "--sampler",
    "random",
    "--pruner",
    "none",
    "--n-evaluations",
    "1",
    "--eval-episodes",
    "1",
    "--no-optim-plots",
    "-n",
    "100",
)


def console_script(name: str) -> str:
    """Path of an installed console command, preferring the one beside the running interpreter."""
    beside = Path(sys.executable).with_name(name)
    found = str(beside) if beside.is_file() else shutil.which(name)
    assert found is not None, f"console command {name!r} is not installed"
    return found


def subprocess_env() -> dict[str, str]:
    """The environment of a CLI subprocess: one torch thread (two threads on two shared cores ran 8x slower)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    env.pop("SB3_HYBRID_NO_ZOO_HOOK", None)
    return env


def zoo_command(*args: str, command: str = "rl_zoo3") -> list[str]:
    """The argument list of ``command args...``."""
    return [console_script(command), *args]


def run_zoo(
    *args: str, cwd: Path, command: str = "rl_zoo3", env: dict[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """Run ``command args...`` in ``cwd`` (``env`` added to the environment), assert it succeeded, return the process."""
    result = subprocess.run(
        zoo_command(*args, command=command),
        cwd=cwd,
        env={**subprocess_env(), **(env or {})},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, f"exit {result.returncode}\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
    return result
