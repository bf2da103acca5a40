"""The RL Zoo hook's start-up files: ``_sb3_hybrid_zoo.pth`` (Python < 3.15) and ``_sb3_hybrid_zoo.start`` (PEP 829).

Each case runs a fresh ``python -S`` (no site-packages, so the installed copies stay out of it) and hands
``site.addsitedir`` a folder that holds the hook module and the start-up files under test, as site-packages
holds them after an install. Where this Python does not implement PEP 829 (before 3.15), the ``.start`` file
is processed as PEP 829 says: each line ``pkg.mod:callable`` resolved with ``pkgutil.resolve_name`` and called
without arguments. ``install`` is counted by wrapping it before the start-up files run.

Needs neither torch nor RL Zoo: it also runs on the second Python of CI (.ci/run).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PTH = ROOT / "_sb3_hybrid_zoo.pth"
START = ROOT / "_sb3_hybrid_zoo.start"
HOOK = ROOT / "sb3_hybrid" / "_zoo_hook.py"

#: Python implements PEP 829 (runs .start files; a matching .start file disables the .pth's import lines)
PEP_829 = sys.version_info >= (3, 15)
#: import lines of .pth files are ignored altogether (PEP 829's schedule: from 3.18)
PTH_IMPORTS_IGNORED = sys.version_info >= (3, 18)

CHILD = r"""
import json, os, pkgutil, site, sys
site_dir, emulate_start = sys.argv[1], sys.argv[2] == "1"
sys.path.insert(0, site_dir)
import _sb3_hybrid_zoo_hook as hook
calls = []
real_install = hook.install
def counting_install():
    calls.append(1)
    real_install()
hook.install = counting_install
site.addsitedir(site_dir)  # what site.py does with every site-packages folder at start-up
if emulate_start:
    for name in sorted(n for n in os.listdir(site_dir) if n.endswith(".start")):
        with open(f"{site_dir}/{name}", encoding="utf-8") as file:
            for line in file:
                line = line.strip()
                if line and not line.startswith("#"):
                    pkgutil.resolve_name(line)()
finders = [f for f in sys.meta_path if getattr(f, "__name__", "") == "ZooRegistrationFinder"]
print(json.dumps({"calls": len(calls), "finders": len(finders), "first": sys.meta_path[0] is hook.ZooRegistrationFinder}))
"""


def run_startup(tmp_path: Path, files: tuple[Path, ...], *, emulate_start: bool, env: dict[str, str] | None = None) -> dict:
    site_dir = tmp_path / "site-packages"
    site_dir.mkdir()
    shutil.copyfile(HOOK, site_dir / "_sb3_hybrid_zoo_hook.py")
    for path in files:
        shutil.copyfile(path, site_dir / path.name)
    child_env = {k: v for k, v in os.environ.items() if k != "SB3_HYBRID_NO_ZOO_HOOK"}
    child_env.update(env or {})
    result = subprocess.run(
        [sys.executable, "-S", "-c", CHILD, str(site_dir), "1" if emulate_start else "0"],
        env=child_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_start_file_names_the_hook_entry_point():
    lines = [line.strip() for line in START.read_text(encoding="utf-8").splitlines() if line.strip()]
    assert lines == ["_sb3_hybrid_zoo_hook:install"]
    # the .pth keeps its import line for Pythons before 3.15
    assert "import _sb3_hybrid_zoo_hook; _sb3_hybrid_zoo_hook.install()" in PTH.read_text(encoding="utf-8").splitlines()


def test_pth_alone_installs_the_hook_once(tmp_path):
    # an interpreter before PEP 829, or a site-packages holding only the .pth
    outcome = run_startup(tmp_path, (PTH,), emulate_start=False)
    expected_calls = 0 if PTH_IMPORTS_IGNORED else 1
    assert outcome == {"calls": expected_calls, "finders": expected_calls, "first": bool(expected_calls)}


def test_start_alone_installs_the_hook_once(tmp_path):
    # a PEP 829 interpreter (emulated before 3.15) where .pth import lines no longer run
    outcome = run_startup(tmp_path, (START,), emulate_start=not PEP_829)
    assert outcome == {"calls": 1, "finders": 1, "first": True}


def test_both_files_as_installed_give_one_hook(tmp_path):
    # What the wheel installs. Before 3.15 the .pth runs; running the .start entry point as well (as a PEP 829
    # interpreter would, were the .pth not disabled) must not add a second finder. From 3.15 the matching .start
    # file disables the .pth's import line, so install runs exactly once.
    outcome = run_startup(tmp_path, (PTH, START), emulate_start=not PEP_829)
    assert outcome["finders"] == 1 and outcome["first"]
    assert outcome["calls"] == (1 if PEP_829 else 2)


def test_real_startup_of_this_python_installs_one_hook(tmp_path):
    # Both files, processed by this interpreter's own site.py only (no emulation): exactly one call.
    outcome = run_startup(tmp_path, (PTH, START), emulate_start=False)
    assert outcome == {"calls": 1, "finders": 1, "first": True}


def test_opt_out_leaves_meta_path_alone(tmp_path):
    outcome = run_startup(tmp_path, (PTH, START), emulate_start=not PEP_829, env={"SB3_HYBRID_NO_ZOO_HOOK": "1"})
    assert outcome["finders"] == 0 and outcome["calls"] >= 1


def installed_site_dirs() -> list[Path]:
    paths = {sysconfig.get_paths()[key] for key in ("purelib", "platlib")}
    return [Path(p) for p in sorted(paths)]


def test_this_environment_has_both_start_up_files():
    # pip install (normal or -e) of this checkout put both files beside the hook module
    site_dir = next((d for d in installed_site_dirs() if (d / "_sb3_hybrid_zoo_hook.py").is_file()), None)
    if site_dir is None:
        pytest.fail(f"sb3-hybrid is not installed in {installed_site_dirs()}: pip install -e . (then rerun)")
    for path in (PTH, START):
        installed = site_dir / path.name
        assert installed.is_file(), f"{installed} missing: reinstall (pip install -e .)"
        assert installed.read_text(encoding="utf-8") == path.read_text(encoding="utf-8"), f"{installed} is stale: reinstall"
    assert (site_dir / "_sb3_hybrid_zoo_hook.py").read_text(encoding="utf-8") == HOOK.read_text(encoding="utf-8"), (
        "the installed hook module is stale: reinstall (pip install -e .)"
    )
