"""RL Zoo's command line on our algorithms after a plain install: train, enjoy, continue, optimize, plot."""

from __future__ import annotations

from pathlib import Path

import pytest
from zoo_cli import TINY, TINY_OPTIMIZE, run_zoo

import peg_envs  # noqa: F401  (registers the ids the zoo tests name)
from sb3_hybrid import zoo

ENV_ID = "PegSquare-v0"

#: TINY with two evaluations of two episodes: all_plots needs curves of two points and fails on one episode
WITH_EVALUATIONS = (*TINY[:2], "--eval-freq", "50", *TINY[4:], "--eval-episodes", "2")

#: TS-MP-DQN and one baseline; pdqn shares MP-DQN's sampler and code path
ALGOS = ("tsmpdqn", "mpdqn")


@pytest.fixture(scope="module", params=ALGOS)
def trained(request, tmp_path_factory) -> tuple[str, Path]:
    """Train with ``rl_zoo3 train`` and no extra flag; the algorithm and the log folder."""
    algo = request.param
    logs = tmp_path_factory.mktemp(f"zoo-{algo}")
    result = run_zoo("train", "--algo", algo, "--env", ENV_ID, "-f", str(logs), *WITH_EVALUATIONS, cwd=logs)
    assert f"hyperparams{Path('/').as_posix()}{algo}.yml" in result.stdout.replace("\\", "/")
    return algo, logs


def test_train_saves_model_with_our_hyperparams(trained):
    algo, logs = trained
    run = logs / algo / f"{ENV_ID}_1"
    assert (run / f"{ENV_ID}.zip").is_file()
    config = (run / ENV_ID / "config.yml").read_text()
    # The paper's values from our YAML file, not a zoo default.
    assert "0.95" in config and "max_primitives: 20" in config
    assert (run / "evaluations.npz").is_file()


def test_enjoy_replays_without_render(trained):
    algo, logs = trained
    args = ("--algo", algo, "--env", ENV_ID, "-f", str(logs), "--no-render", "-n", "30", "--seed", "0")
    result = run_zoo("enjoy", *args, cwd=logs)
    assert "Episode Reward" in result.stdout


def test_continue_training(trained, tmp_path):
    algo, logs = trained
    agent = logs / algo / f"{ENV_ID}_1" / f"{ENV_ID}.zip"
    result = run_zoo("train", "--algo", algo, "--env", ENV_ID, "-f", str(tmp_path), *TINY, "-i", str(agent), cwd=tmp_path)
    assert "Loading pretrained agent" in result.stdout
    assert (tmp_path / algo / f"{ENV_ID}_1" / f"{ENV_ID}.zip").is_file()


def test_optimize_two_trials(trained, tmp_path):
    import optuna

    algo, _ = trained
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    args = ("--storage", storage, "--study-name", "local", "--seed", "0", "-f", str(tmp_path))
    run_zoo("train", "--algo", algo, "--env", ENV_ID, *TINY_OPTIMIZE, *args, "-params", "learning_starts:50", cwd=tmp_path)
    study = optuna.load_study(study_name="local", storage=storage)
    assert len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))) == 2


# The plots read only the logs, which have the same form for every algorithm: one is enough.
@pytest.mark.parametrize("trained", ALGOS[:1], indirect=True)
def test_plots(trained, tmp_path):
    algo, logs = trained
    # plot_from_file fails on a single run: add a second seed.
    run_zoo("train", "--algo", algo, "--env", ENV_ID, "-f", str(logs), *WITH_EVALUATIONS, "--seed", "1", cwd=logs)
    run_zoo("plot_train", "-a", algo, "-e", ENV_ID, "-f", str(logs), "-w", "1", cwd=tmp_path)
    run_zoo("plot_train", "-a", algo, "-e", ENV_ID, "-f", str(logs), "-w", "1", "-y", "success", cwd=tmp_path)
    output = tmp_path / "results"
    run_zoo("all_plots", "-a", algo, "-e", ENV_ID, "-f", str(logs), "--no-display", "-o", str(output), cwd=tmp_path)
    assert output.with_suffix(".pkl").is_file()
    run_zoo("plot_from_file", "-i", str(output), "-o", str(tmp_path / "plot"), cwd=tmp_path)


@pytest.mark.parametrize(("env_id", "ours"), [("PegSquareDiscrete-v0", True), ("CartPole-v1", False)])
def test_zoo_algorithm_reads_our_file_for_our_ids_only(env_id, ours, tmp_path):
    result = run_zoo("train", "--algo", "dqn", "--env", env_id, "-f", str(tmp_path), *TINY, cwd=tmp_path)
    loaded = next(line for line in result.stdout.splitlines() if line.startswith("Loading hyperparameters from"))
    assert (str(zoo.hyperparams_dir()) in loaded) == ours, loaded
    assert (tmp_path / "dqn" / f"{env_id}_1" / f"{env_id}.zip").is_file()
