"""The project's text states the current release: no lab-notebook history, short pages, small benchmark modules.

The phrases below date a text to a moment of its development (a session, an issue, a commit, a machine); git
keeps that history, and a reader of the release cannot act on it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HISTORY = re.compile(r"this session|previous commit|\bissue [0-9]+|earlier day|\bEPYC\b", re.IGNORECASE)
#: where the release's text lives: pages, docstrings and comments
TEXT_GLOBS = (
    "README.md", "CHANGELOG.md", "docs/**/*.md", "docs/**/*.rst", "docs/conf.py", "sb3_hybrid/**/*.py",
    "peg_envs/**/*.py", "benchmarks/**/*.py", "benchmarks/**/*.md", "examples/*.py", "hyperparams/*.yml",
    "results/*.md", "results/baselines/*.md", "tests/*.py", ".ci/*",
)


def text_files() -> list[Path]:
    files = {path for pattern in TEXT_GLOBS for path in ROOT.glob(pattern) if "_build" not in path.parts}
    return sorted(files)


def test_the_text_globs_find_the_project() -> None:
    names = {path.relative_to(ROOT).as_posix() for path in text_files()}
    assert {"README.md", "CHANGELOG.md", "sb3_hybrid/__init__.py", "peg_envs/__init__.py"} <= names


@pytest.mark.parametrize("path", text_files(), ids=lambda path: path.relative_to(ROOT).as_posix())
def test_no_development_history(path: Path) -> None:
    hits = [
        f"{number}: {line.strip()[:100]}"
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
        if HISTORY.search(line) and "HISTORY = re.compile" not in line
    ]
    assert not hits, f"{path.relative_to(ROOT)} dates itself:\n" + "\n".join(hits)


def test_readme_is_short() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; the rest belongs in docs/"


def test_changelog_entries_are_one_or_two_sentences() -> None:
    long = [line[:60] for line in (ROOT / "CHANGELOG.md").read_text(encoding="utf-8").splitlines() if len(line) > 300]
    assert not long, f"CHANGELOG.md entries over 300 characters: {long}"


def test_benchmark_modules_are_small() -> None:
    large = {
        path.relative_to(ROOT).as_posix(): n
        for path in (ROOT / "benchmarks").rglob("*.py")
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > 450
    }
    assert not large, f"benchmarks/ modules over 450 lines: {large}"


def test_results_hold_data_and_pages_only() -> None:
    scripts = [path.relative_to(ROOT).as_posix() for path in (ROOT / "results").rglob("*.py")]
    assert not scripts, f"results/ holds scripts (they belong in benchmarks/): {scripts}"


def test_readme_results_are_the_result_pages_numbers() -> None:
    """Every "mean ± std" of the README's Results section is a number of the pages the benchmarks write, so the
    README cannot drift from what `python benchmarks/paper_table.py`, `python benchmarks/quickstart.py` and
    `python -m benchmarks.sim_to_real` regenerate."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    results = readme.split("## Results", 1)[1].split("\n## ", 1)[0]
    pages = "".join(page.read_text(encoding="utf-8") for page in (ROOT / "results").rglob("*.md") if page.name in
                    ("paper_table.md", "quickstart.md", "sim_to_real.md"))
    numbers = re.findall(r"\d+\.\d ± \d+\.\d", results)
    assert len(numbers) >= 10, "the README's Results section lost its tables"
    missing = [number for number in numbers if number not in pages]
    assert not missing, f"README results not in a results/ paper_table.md, quickstart.md or sim_to_real.md: {missing}"
