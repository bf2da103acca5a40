"""The scripts under examples/ run to the end on their tiny budgets (each example's ``--quick`` or equivalent).

Add an example by adding a row to ``EXAMPLES``: the script, its arguments, and text its output must contain.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

# (script under examples/, arguments, strings the output must contain)
EXAMPLES = [
    ("transfer.py", ["--quick"], ["direct transfer to PegTriangle-v0", "fine-tuning on PegPentagon-v0", "PegPentagon-v0  "]),
    ("train_peg_square.py", ["--quick"], ["trained 300 primitives", "PegSquare-v0: deterministic success", "/3"]),
    ("custom_env.py", ["--quick"], ["HybridPoint-v0 after 300 steps: success rate", "first action from"]),
    ("custom_env_zoo.py", ["--quick"], ["rl_zoo3 train --algo tsmpdqn --env HybridPoint-v0", "Mean reward"]),
    ("sim_to_real.py", ["--quick"], ["safety limits on) at 127.0.0.1:", "episode 0 (seed 0)", "PegReal-v0 on the twin: "]),
    ("record_video.py", ["--quick"], ["frames at 1.67 fps (robot time)", ".mp4"]),
    ("masked_peg.py", ["--quick"], ["without the mask", "with the mask   : trained 200", "0 insertions before contact"]),
]


@pytest.mark.parametrize("script, args, expected", EXAMPLES, ids=[row[0] for row in EXAMPLES])
def test_example_runs(script, args, expected, tmp_path):
    # One torch thread: two on two shared cores ran several times slower (see tests/zoo_cli.py).
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    result = subprocess.run(
        [sys.executable, str(REPO / "examples" / script), *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    for text in expected:
        assert text in result.stdout, result.stdout
