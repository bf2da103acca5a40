"""Packaging: what the wheel and the editable wheel hold, the one source of the version, license and citation files."""

from __future__ import annotations

import email
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
import yaml

import peg_envs
import sb3_hybrid

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
VERSION = PYPROJECT["project"]["version"]

#: files a wheel must carry at the top of site-packages, and the source each is a copy of
TOP_LEVEL = {
    "_sb3_hybrid_zoo.pth": ROOT / "_sb3_hybrid_zoo.pth",
    "_sb3_hybrid_zoo.start": ROOT / "_sb3_hybrid_zoo.start",
    "_sb3_hybrid_zoo_hook.py": ROOT / "sb3_hybrid" / "_zoo_hook.py",
}


def build(source: Path, out: Path, kind: str) -> Path:
    """Build a wheel of the project in ``source`` with hatchling's PEP 517/660 hooks; ``kind``: wheel or editable."""
    out.mkdir(parents=True, exist_ok=True)
    code = f"import sys; from hatchling.build import build_{kind}; print(build_{kind}(sys.argv[1]))"
    result = subprocess.run(
        [sys.executable, "-c", code, str(out)], cwd=source, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    return out / result.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    return build(ROOT, tmp_path_factory.mktemp("wheel"), "wheel")


def metadata(wheel_file: Path) -> email.message.Message:
    with zipfile.ZipFile(wheel_file) as archive:
        name = next(n for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
        return email.message_from_bytes(archive.read(name))


def test_installed_versions_agree_with_pyproject():
    assert sb3_hybrid.__version__ == peg_envs.__version__ == VERSION, "stale install? pip install -e ."


def test_wheel_holds_startup_files_types_and_license(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for name, source in TOP_LEVEL.items():
            assert name in names
            assert archive.read(name) == source.read_bytes()
        assert {"sb3_hybrid/py.typed", "peg_envs/py.typed"} <= names
        assert f"sb3_hybrid-{VERSION}.dist-info/licenses/LICENSE" in names
        assert "sb3_hybrid/hyperparams/tsmpdqn.yml" in names
        assert not any("__pycache__" in n or n.startswith(("tests/", "results/", "benchmarks/")) for n in names)
    meta = metadata(wheel)
    assert meta["Version"] == VERSION
    assert meta["License-Expression"] == "MIT"
    assert meta["Requires-Python"] == PYPROJECT["project"]["requires-python"]
    requires = [r.replace("'", '"') for r in meta.get_all("Requires-Dist")]
    assert any(r.startswith("rl-zoo3[plots]") and r.endswith('extra == "zoo"') for r in requires), requires
    assert any(r.startswith("psycopg[binary]") and r.endswith('extra == "test"') for r in requires), requires
    assert "Typing :: Typed" in meta.get_all("Classifier")
    assert any(url.startswith("Paper, https://arxiv.org/abs/2110.12618") for url in meta.get_all("Project-URL"))


def test_editable_wheel_holds_startup_files(tmp_path):
    editable = build(ROOT, tmp_path, "editable")
    with zipfile.ZipFile(editable) as archive:
        names = set(archive.namelist())
        for name, source in TOP_LEVEL.items():
            assert name in names
            assert archive.read(name) == source.read_bytes()


def test_version_has_one_source(tmp_path):
    # Change the version in pyproject.toml alone, build, and import both packages from that wheel.
    source = tmp_path / "src"
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("sb3_hybrid", "peg_envs", "hyperparams"):
        shutil.copytree(ROOT / name, source / name, ignore=skip)
    for name in ("README.md", "LICENSE", "_sb3_hybrid_zoo.pth", "_sb3_hybrid_zoo.start"):
        shutil.copyfile(ROOT / name, source / name)
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert text.count(f'\nversion = "{VERSION}"\n') == 1
    (source / "pyproject.toml").write_text(text.replace(f'\nversion = "{VERSION}"\n', '\nversion = "9.8.7"\n'))
    wheel_file = build(source, tmp_path / "dist", "wheel")
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(wheel_file) as archive:
        archive.extractall(unpacked)
    code = (
        "import peg_envs, sb3_hybrid; "
        "print(sb3_hybrid.__version__, peg_envs.__version__, sb3_hybrid.__file__.startswith(__import__('sys').argv[1]))"
    )
    env = {**os.environ, "PYTHONPATH": str(unpacked), "SB3_HYBRID_NO_ZOO_HOOK": "1"}
    result = subprocess.run(
        [sys.executable, "-c", code, str(unpacked)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["9.8.7", "9.8.7", "True"]


def test_license_and_citation_match_pyproject():
    assert PYPROJECT["project"]["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License\n")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["cff-version"] == "1.2.0" and citation["type"] == "software"
    assert str(citation["version"]) == VERSION
    assert citation["license"] == "MIT"
    (paper,) = citation["references"]
    assert paper["title"] == (
        "Learning Insertion Primitives with Discrete-Continuous Hybrid Action Space for Robotic Assembly Tasks"
    )
    assert [a["family-names"] for a in paper["authors"]] == ["Zhang", "Jin", "Wang", "Zhu", "Tomizuka"]
    assert paper["year"] == 2022 and "ICRA" in paper["conference"]["name"]
