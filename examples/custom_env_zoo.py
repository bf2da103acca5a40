"""Your own hybrid-action env through RL Zoo: train, then evaluate with ``rl_zoo3 enjoy``.

The env is ``HybridPoint-v0`` from ``examples/custom_env.py`` (importing that module registers it); RL Zoo imports
it with ``--gym-packages custom_env`` and reads the hyperparameters, the parameter layout included, from
``examples/custom_env.yml``. The commands this script runs, from a directory of your choice::

    PYTHONPATH=<repo>/examples rl_zoo3 train --algo tsmpdqn --env HybridPoint-v0 --gym-packages custom_env \\
        --conf-file <repo>/examples/custom_env.yml -f logs --seed 0 --eval-freq -1
    PYTHONPATH=<repo>/examples rl_zoo3 enjoy --algo tsmpdqn --env HybridPoint-v0 --gym-packages custom_env \\
        -f logs -n 200 --no-render

``tsmpdqn`` is a valid ``--algo`` because installing sb3-hybrid registers its algorithms with RL Zoo (see
docs/guide/rl_zoo.md). Each runs in a subprocess, as on a command line.

Usage::

    python examples/custom_env_zoo.py            # the yml's 5,000 steps
    python examples/custom_env_zoo.py --quick    # 200 steps: only shows the route works
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent


def zoo(*args: str, cwd: str) -> str:
    """Run ``rl_zoo3 args...`` in ``cwd`` with ``examples/`` importable; return its output, fail loudly."""
    command = shutil.which("rl_zoo3") or str(Path(sys.executable).with_name("rl_zoo3"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")]),
           "OMP_NUM_THREADS": "1"}  # one torch thread: small networks, and more only contend for the cores
    print("$", "rl_zoo3", " ".join(args), flush=True)
    result = subprocess.run([command, *args], cwd=cwd, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"rl_zoo3 failed ({result.returncode}):\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a tiny budget that only shows the route works")
    parser.add_argument("--folder", help="log folder (default: a temporary directory, deleted at the end)")
    args = parser.parse_args()
    common = ("--algo", "tsmpdqn", "--env", "HybridPoint-v0", "--gym-packages", "custom_env")
    budget = ("-n", "200") if args.quick else ()
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.folder or scratch
        zoo("train", *common, "--conf-file", str(EXAMPLES / "custom_env.yml"), "-f", folder, "--seed", "0",
            "--eval-freq", "-1", *budget, cwd=folder)
        out = zoo("enjoy", *common, "-f", folder, "-n", "50" if args.quick else "200", "--no-render", cwd=folder)
        lines = [line for line in out.splitlines() if line.startswith(("Mean reward", "Mean episode length"))]
        print("\n".join(lines) or out[-1500:])


if __name__ == "__main__":
    main()
