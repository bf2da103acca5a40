"""HPPO in RL Zoo: its hyperparameter file, its sampler, and ``rl_zoo3 train/enjoy/optimize --algo hppo``."""

from __future__ import annotations

import gymnasium as gym
import pytest
import yaml
from zoo_cli import run_zoo

import peg_envs
from sb3_hybrid import HPPO, zoo

#: a rollout of 32 primitives and one update: seconds, not minutes
TINY_HPPO = ("-n", "64", "--eval-freq", "-1", "--seed", "0", "-params", "n_envs:1", "n_steps:32", "batch_size:32")


def test_hppo_is_registered_with_its_sampler_and_converter():
    assert zoo.ALGORITHMS["hppo"] is HPPO
    assert zoo.CONVERTERS["hppo"] is zoo.convert_hppo_params
    assert all(env_id in gym.registry for env_id in zoo.TOY_ENV_IDS)


def test_hyperparams_cover_the_peg_and_toy_envs():
    entries = yaml.safe_load((zoo.hyperparams_dir() / "hppo.yml").read_text())
    for env_id in (*peg_envs.SIM_ENV_IDS, "PegReal-v0", *zoo.TOY_ENV_IDS):
        assert entries[env_id]["n_timesteps"] > 0
        gym.spec(env_id)  # a registered id
    assert entries["PegSquare-v0"]["gamma"] == 0.95 and entries["PegSquare-v0"]["handle_timeout_termination"] is False


def test_sampler_gives_constructor_arguments():
    optuna = pytest.importorskip("optuna")
    for seed in range(5):
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed)).ask()
        kwargs = zoo.sample_hppo_params(trial, 0, 1, {})
        assert kwargs["batch_size"] <= kwargs["n_steps"]
        assert zoo.convert_hppo_params(trial.params) == kwargs
        HPPO("MlpPolicy", "HybridBandit-v0", **kwargs)


def test_train_enjoy_and_optimize_on_a_peg_env(tmp_path):
    result = run_zoo("train", "--algo", "hppo", "--env", "PegSquare-v0", "-f", str(tmp_path), *TINY_HPPO, cwd=tmp_path)
    assert "hyperparams/hppo.yml" in result.stdout.replace("\\", "/")
    assert (tmp_path / "hppo" / "PegSquare-v0_1" / "PegSquare-v0.zip").is_file()
    args = ("--algo", "hppo", "--env", "PegSquare-v0", "-f", str(tmp_path), "--no-render", "-n", "60", "--seed", "0")
    assert "Episode Reward" in run_zoo("enjoy", *args, cwd=tmp_path).stdout
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    run_zoo(
        "train", "--algo", "hppo", "--env", "HybridBandit-v0", "-optimize", "--n-trials", "2", "--n-jobs", "1",
        "--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--eval-episodes", "2", "--no-optim-plots",
        "-n", "512", "--storage", storage, "--study-name", "hppo", "--seed", "0", "-f", str(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    optuna = pytest.importorskip("optuna")
    study = optuna.load_study(study_name="hppo", storage=storage)
    assert len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))) == 2
