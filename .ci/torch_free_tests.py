"""Print the pytest arguments of the torch-free part of the suite, for the second Python of .ci/run.

That Python has MuJoCo, Gymnasium and NumPy but no torch (PyPI has only multi-GB CUDA builds of it for other
Pythons than the one whose CPU wheel lies on this disk), so it runs every test module whose module-level
imports need none of the RL libraries, and deselects the tests of such a module that import one themselves.
New tests join by themselves. Only modules that need torch in another way (a subprocess) are listed here.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

#: top-level packages that import torch (or are absent from the torch-free environment)
NEEDS_TORCH = {"torch", "stable_baselines3", "sb3_contrib", "sb3_hybrid", "rl_zoo3", "zoo_cli", "tensorboard"}
NEEDS_TORCH |= {"optuna", "psycopg", "postgres_server", "hatchling"}  # not installed there either
NEEDS_TORCH |= {"benchmarks"}  # the repository's scripts import sb3_hybrid, and that pytest keeps the root off sys.path

#: modules that need torch without importing it, in subprocesses: the examples, the paper-table, quick-start and
#: HPPO benchmarks (all train); test_rendering runs tests/render_checks.py in a pytest of its own, which loads
#: tests/conftest.py (torch) and trains with RL Zoo; test_tuning_protocol imports benchmarks.tuning_protocol, which
#: imports the paper-table package benchmarks.experiments (sb3_hybrid.zoo, yaml)
EXCLUDED = {
    "test_examples.py",
    "test_hppo_benchmark.py",
    "test_paper_table.py",
    "test_quickstart_benchmark.py",
    "test_rendering.py",
    "test_tuning_protocol.py",
}


def imported(node: ast.AST) -> set[str]:
    names = set()
    for child in ast.walk(node):
        if isinstance(child, ast.Import):
            names |= {alias.name.split(".")[0] for alias in child.names}
        elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
            names.add(child.module.split(".")[0])
    return names


def main(tests: Path) -> list[str]:
    args = []
    for path in sorted(tests.glob("test_*.py")):
        if path.name in EXCLUDED:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        module_level = [node for node in tree.body if isinstance(node, ast.Import | ast.ImportFrom)]
        if any(imported(node) & NEEDS_TORCH for node in module_level):
            continue
        args.append(str(path))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef | ast.ClassDef) and node.name.startswith(("test", "Test")):
                if imported(node) & NEEDS_TORCH:
                    args += ["--deselect", f"{path}::{node.name}"]
    return args


if __name__ == "__main__":
    print("\n".join(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("tests"))))
