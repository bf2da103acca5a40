"""Distributed hyperparameter search: RL Zoo workers sharing one Optuna study through --storage / --study-name."""

from __future__ import annotations

import subprocess

import pytest
from zoo_cli import TINY_OPTIMIZE, subprocess_env, zoo_command

optuna = pytest.importorskip("optuna")

N_WORKERS = 2
TRIALS_PER_WORKER = 2


def test_two_workers_share_one_study(tmp_path):
    # SQLite stands in for the PostgreSQL URL of a multi-machine search (docs/zoo.md); the workers only see the URL.
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    # Create the study first: two workers creating the same SQLite study at once can race on the schema.
    optuna.create_study(study_name="shared", storage=storage, direction="maximize")
    args = ("--storage", storage, "--study-name", "shared", "--n-trials", str(TRIALS_PER_WORKER))
    args += ("-params", "learning_starts:50")
    folders = [tmp_path / f"worker{seed}" for seed in range(N_WORKERS)]
    for folder in folders:
        folder.mkdir()
    workers = [
        subprocess.Popen(
            zoo_command("train", "--algo", "tsmpdqn", "--env", "PegSquare-v0", *TINY_OPTIMIZE, *args, "--seed", str(seed)),
            cwd=folder,
            env=subprocess_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for seed, folder in enumerate(folders)
    ]
    outputs = [worker.communicate(timeout=300)[0] for worker in workers]
    for worker, output in zip(workers, outputs):
        assert worker.returncode == 0, output[-4000:]
    study = optuna.load_study(study_name="shared", storage=storage)
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(complete) >= N_WORKERS * TRIALS_PER_WORKER
    # each worker ran its own trials into the shared study
    assert all(output.count("finished with value") >= TRIALS_PER_WORKER for output in outputs)
