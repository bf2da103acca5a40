"""Distributed hyperparameter search on PostgreSQL: the commands of docs/guide/rl_zoo.md ("Distributed search"), as written.

The commands are read from the page: the SQL that creates the user and database (``sudo -u postgres psql``
becomes ``psql <superuser URL>``), ``optuna create-study``, two ``rl_zoo3 train -optimize`` workers at once on
one study, ``optuna trials`` / ``best-trial``, and training with a stored trial's hyperparameters. The only
changes: the database host of the page's URL becomes the test server's, and a tiny budget is appended to the
training commands (argparse lets a later option win).

The server: ``SB3_HYBRID_TEST_POSTGRES_URL`` (a superuser URL; ``.ci/run`` starts a throwaway server and sets
it), else a throwaway server started here by ``tests/postgres_server.py``. Neither available is a failure.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import optuna
import postgres_server
import psycopg  # noqa: F401  (SQLAlchemy 2.1's driver of postgresql:// URLs; an ImportError here names what is missing)
import pytest
from zoo_cli import subprocess_env

DOCS = Path(__file__).resolve().parent.parent / "docs" / "guide" / "rl_zoo.md"

#: appended to the workers' command: 2 trials of 100 primitives each, one evaluation of one episode
TINY_WORKER = ("-n", "100", "--n-trials", "2", "--n-jobs", "1", "--n-evaluations", "1", "--eval-episodes", "1")
TINY_WORKER += ("--no-optim-plots", "-params", "learning_starts:50")
#: appended to the training command
TINY_TRAIN = ("-n", "100", "--eval-freq", "-1", "-params", "learning_starts:50")
N_WORKERS = 2


def documented_commands() -> list[str]:
    """The shell commands of the PostgreSQL part of "Distributed search", continuation lines joined."""
    text = DOCS.read_text(encoding="utf-8")
    section = text[text.index("### Distributed search") :]
    section = section[: section.index("\n## ")]
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S):
        if "sqlite:" in block:
            continue  # the one-machine example
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                commands.append(" ".join(line.split()))
    return commands


def classify(commands: list[str]) -> dict[str, list[str]]:
    kinds: dict[str, list[str]] = {}
    for command in commands:
        if command.startswith("sudo -u postgres psql "):
            kind = "sql"
        elif command.startswith(("sudo systemctl", "pip install")):
            kind = "setup"
        elif command.startswith("optuna "):
            kind = command.split()[1]
        elif command.startswith("rl_zoo3 train") and " -optimize " in command:
            kind = "worker"
        elif command.startswith("rl_zoo3 train") and "--trial-id" in command:
            kind = "train-trial"
        else:
            raise AssertionError(f"docs/guide/rl_zoo.md has a command this test does not know how to run: {command}")
        kinds.setdefault(kind, []).append(command)
    return kinds


@pytest.fixture(scope="module")
def superuser_url() -> Iterator[str]:
    url = os.environ.get("SB3_HYBRID_TEST_POSTGRES_URL")
    if url:
        yield url
        return
    try:
        postgres_server.bindir()
    except postgres_server.PostgresNotFound as error:
        pytest.fail(f"no PostgreSQL server for the distributed-tuning test: {error}")
    # not under pytest's tmp_path, whose folders only we may enter: run as root, the server runs as another user
    folder = Path(tempfile.mkdtemp(prefix="sb3-hybrid-pg-"))
    try:
        yield postgres_server.start(folder)
    finally:
        postgres_server.stop(folder)
        shutil.rmtree(folder, ignore_errors=True)


def psql() -> str:
    found = shutil.which("psql")
    if found is None:
        try:
            candidate = postgres_server.bindir() / "psql"
        except postgres_server.PostgresNotFound:
            candidate = None
        found = str(candidate) if candidate is not None and candidate.is_file() else None
    if found is None:
        pytest.fail("PostgreSQL's client psql is not installed (Debian/Ubuntu: apt-get install postgresql-client)")
    return found


def command_env() -> dict[str, str]:
    """The environment of a documented command: this Python's rl_zoo3 and optuna first on PATH."""
    env = subprocess_env()
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def start(command: list[str] | str, cwd: Path, **kwargs) -> subprocess.Popen:
    """Start ``command``: an argument list, or a line for bash (the documented ones use $RANDOM and $(hostname))."""
    shell = isinstance(command, str)
    executable = "/bin/bash" if shell else None
    return subprocess.Popen(command, shell=shell, executable=executable, cwd=cwd, env=command_env(), text=True, **kwargs)


def run(command: list[str] | str, cwd: Path, timeout: float = 300) -> str:
    process = start(command, cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    stdout, stderr = process.communicate(timeout=timeout)
    result = subprocess.CompletedProcess(command, process.returncode, stdout, stderr)
    assert result.returncode == 0, f"{command}\nexit {result.returncode}\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
    return result.stdout


def test_documented_postgresql_search(superuser_url, tmp_path):
    kinds = classify(documented_commands())
    assert sorted(kinds) == ["best-trial", "create-study", "setup", "sql", "train-trial", "trials", "worker"], kinds
    assert any("psycopg[binary]" in c for c in kinds["setup"] if c.startswith("pip install"))

    # the page's storage URL, on the test server's host and port
    documented_storage = re.search(r"postgresql://\S+", kinds["create-study"][0]).group(0)
    server = urlsplit(superuser_url)
    documented = urlsplit(documented_storage)
    netloc = f"{documented.username}:{documented.password}@{server.hostname}:{server.port}"
    storage = documented._replace(netloc=netloc).geturl()
    study_name = re.search(r"--study-name (\S+)", kinds["create-study"][0]).group(1)

    def ours(command: str) -> str:
        return command.replace(documented_storage, storage)

    # the user and the database (dropped again at the end)
    as_superuser = [psql(), superuser_url, "-v", "ON_ERROR_STOP=1"]
    for command in kinds["sql"]:
        run([*as_superuser, *shlex.split(command.removeprefix("sudo -u postgres psql "))], tmp_path)
    try:
        run(ours(kinds["create-study"][0]), tmp_path)
        (worker_command,) = kinds["worker"]
        folders = [tmp_path / f"machine{i}" for i in range(N_WORKERS)]
        workers = []
        for folder in folders:
            folder.mkdir()
            line = f"{ours(worker_command)} {shlex.join(TINY_WORKER)}"
            workers.append(start(line, folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
        outputs = [worker.communicate(timeout=600)[0] for worker in workers]
        for worker, output in zip(workers, outputs):
            assert worker.returncode == 0, output[-4000:]
        # each worker ran its own trials into the one study
        assert all(output.count("finished with value") >= 2 for output in outputs), [o[-2000:] for o in outputs]
        study = optuna.load_study(study_name=study_name, storage=storage)
        finished = [t for t in study.trials if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)]
        assert len(finished) >= N_WORKERS * 2, study.trials

        (trials_command,) = kinds["trials"]
        listing = run(ours(trials_command), tmp_path)
        assert len(re.findall(r"^\|\s*\d+\s*\|", listing, flags=re.M)) == len(study.trials), listing
        (best_command,) = kinds["best-trial"]
        best_listing = run(ours(best_command), tmp_path)
        assert re.findall(r"^\|\s*(\d+)\s*\|", best_listing, flags=re.M) == [str(study.best_trial.number)], best_listing

        # train with a stored trial: the best one, unless it is trial 0, which RL Zoo 2.9 cannot load (docs/guide/rl_zoo.md)
        complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE and t.number > 0]
        trial = max(complete, key=lambda t: t.value)
        (train_command,) = kinds["train-trial"]
        train_command = re.sub(r"--trial-id \d+", f"--trial-id {trial.number}", ours(train_command))
        trained = run(f"{train_command} {shlex.join(TINY_TRAIN)}", tmp_path / "machine0")
        assert "Loading from Optuna study..." in trained
        # the printed hyperparameters (an OrderedDict: "('learning_rate', x)" before Python 3.12, "'learning_rate': x" after)
        value = re.escape(repr(trial.params["learning_rate"]))
        assert re.search(rf"'learning_rate'(, |: ){value}\b", trained), trained[-4000:]
    finally:
        database = re.search(r"CREATE DATABASE (\w+)", " ".join(kinds["sql"])).group(1)
        user = re.search(r"CREATE USER (\w+)", " ".join(kinds["sql"])).group(1)
        for statement in (f"DROP DATABASE IF EXISTS {database} WITH (FORCE);", f"DROP USER IF EXISTS {user};"):
            run([*as_superuser, "-c", statement], tmp_path)
