"""RL Zoo registration: lazy start-up hook, explicit registration, hyperparameter files and their lookup."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from zoo_cli import TINY, run_zoo, subprocess_env

import peg_envs
from sb3_hybrid import zoo

#: the hybrid-action ids our algorithms train on: every simulated env and the real robot
HYBRID_ENV_IDS = (*peg_envs.SIM_ENV_IDS, "PegReal-v0")


def python(code: str, *flags: str, cwd: Path | None = None) -> str:
    result = subprocess.run(
        [sys.executable, *flags, "-c", code], env=subprocess_env(), cwd=cwd, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_startup_imports_nothing_heavy():
    heavy = ("torch", "stable_baselines3", "rl_zoo3", "sb3_hybrid", "optuna")
    loaded = python(f"import sys; print([m for m in {heavy!r} if m in sys.modules])")
    assert loaded == "[]"
    # the hook is installed, not merely absent
    assert python("import sys; print(any(getattr(f, '__name__', '') == 'ZooRegistrationFinder' for f in sys.meta_path))") == (
        "True"
    )


def test_hook_registers_on_rl_zoo_import():
    code = (
        "from rl_zoo3 import ALGOS; from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER; import gymnasium as gym; "
        "print(sorted(set(ALGOS) & {'tsmpdqn', 'mpdqn', 'pdqn'}), 'tsmpdqn' in HYPERPARAMS_SAMPLER, "
        "'PegSquare-v0' in gym.registry)"
    )
    assert python(code) == "['mpdqn', 'pdqn', 'tsmpdqn'] True True"


def test_explicit_registration_without_startup_files():
    # -S skips site (and .pth files); put site-packages and the checkout on the path by hand.
    paths = [p for p in sys.path if p]
    code = (
        f"import sys; sys.path[:0] = {paths!r}; import sb3_hybrid.zoo; sb3_hybrid.zoo.register(); sb3_hybrid.zoo.register(); "
        "from rl_zoo3 import ALGOS; print('tsmpdqn' in ALGOS)"
    )
    assert python(code, "-S") == "True"


def test_start_file_entry_point_alone_registers(tmp_path):
    # Python >= 3.15 calls the PEP 829 entry point of _sb3_hybrid_zoo.start instead of the .pth's import line:
    # with no start-up file run (-S), calling that entry point is enough for RL Zoo to know the algorithms.
    paths = [p for p in sys.path if p]
    (entry_point,) = (Path(__file__).parent.parent / "_sb3_hybrid_zoo.start").read_text().split()
    code = (
        f"import pkgutil, sys; sys.path[:0] = {paths!r}; "
        f"pkgutil.resolve_name({entry_point!r})(); "
        "from rl_zoo3 import ALGOS; from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER; "
        "print('tsmpdqn' in ALGOS, 'tsmpdqn' in HYPERPARAMS_SAMPLER)"
    )
    assert python(code, "-S") == "True True"


def test_user_custom_envs_module_is_not_shadowed(tmp_path):
    (tmp_path / "custom_envs.py").write_text("MARK = 'user'\n")
    assert python("import rl_zoo3.import_envs, custom_envs; print(custom_envs.MARK)", cwd=tmp_path) == "user"


def test_wrapper_command_trains_without_the_hook(tmp_path):
    args = ("train", "--algo", "pdqn", "--env", "PegRound-v0", "-f", str(tmp_path), *TINY)
    run_zoo(*args, command="sb3-hybrid-zoo", env={"SB3_HYBRID_NO_ZOO_HOOK": "1"}, cwd=tmp_path)
    assert (tmp_path / "pdqn" / "PegRound-v0_1" / "PegRound-v0.zip").is_file()


@pytest.mark.parametrize("algo", sorted(zoo.OFF_POLICY_ALGORITHMS))
def test_hyperparams_cover_every_env(algo):
    entries = yaml.safe_load((zoo.hyperparams_dir() / f"{algo}.yml").read_text())
    for env_id in HYBRID_ENV_IDS:
        assert env_id in entries
        assert entries[env_id]["n_timesteps"] > 0
        assert entries[env_id]["gamma"] == 0.95 and entries[env_id]["batch_size"] == 128
        assert entries[env_id]["buffer_size"] == 10_000
    assert entries["PegSquare-v0"].get("policy_noise_initial", 0.0) == (0.2 if algo == "tsmpdqn" else 0.0)


def test_default_config_prefers_ours_only_for_our_envs(tmp_path):
    zoo_file = str(tmp_path / "dqn.yml")
    assert zoo.default_config("tsmpdqn", "PegSquare-v0", str(tmp_path / "tsmpdqn.yml")) == str(
        zoo.hyperparams_dir() / "tsmpdqn.yml"
    )
    # the zoo keeps its own file for its own envs
    assert zoo.default_config("dqn", "CartPole-v1", zoo_file) == zoo_file
    # our algorithms on an env we have no entry for: our file, so the zoo's error names it
    assert zoo.default_config("mpdqn", "CartPole-v1", str(tmp_path / "mpdqn.yml")) == str(zoo.hyperparams_dir() / "mpdqn.yml")


def test_samplers_give_constructor_arguments():
    optuna = pytest.importorskip("optuna")
    for algo in zoo.OFF_POLICY_ALGORITHMS:  # HPPO's: tests/test_zoo_hppo.py
        sampler = zoo.SAMPLERS[algo]
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
        kwargs = sampler(trial, 0, 1, {})
        assert 0.9 <= kwargs["gamma"] < 1 and kwargs["batch_size"] in (32, 64, 128, 256)
        assert ("policy_noise_initial" in kwargs) == (algo == "tsmpdqn")
        # --trial-id re-creates the arguments from the stored params
        assert zoo.convert_hybrid_params(trial.params) == kwargs
        zoo.ALGORITHMS[algo]("MlpPolicy", "PegSquare-v0", **kwargs)


@pytest.mark.parametrize("eval_env_kwargs", [None, {"max_primitives": 10}])
def test_evaluation_env_gets_the_files_env_kwargs(eval_env_kwargs, tmp_path):
    # RL Zoo 2.9 alone evaluates on the env's defaults: a 6-D twist for sac.yml's 4-D one, so the first
    # --eval-freq evaluation (or any -optimize trial) of a velocity model failed
    import argparse

    from rl_zoo3.exp_manager import ExperimentManager

    zoo.register()
    manager = ExperimentManager(
        argparse.Namespace(),
        "sac",
        "PegSquareVelocity-v0",
        str(tmp_path),
        n_timesteps=10,
        eval_freq=5,
        verbose=0,
        eval_env_kwargs=eval_env_kwargs,
    )
    hyperparams, _ = manager.read_hyperparameters()
    manager._preprocess_hyperparams(hyperparams)
    train_env = manager.create_envs(1, no_log=True)
    eval_env = manager.create_envs(1, eval_env=True)
    if eval_env_kwargs is None:
        assert manager.eval_env_kwargs == manager.env_kwargs and manager.env_kwargs["rotation_axes"] == "z"
        assert eval_env.action_space == train_env.action_space and eval_env.action_space.shape == (4,)
    else:  # an explicit --eval-env-kwargs is kept as given
        assert manager.eval_env_kwargs == eval_env_kwargs
        assert eval_env.action_space.shape == (6,)
    train_env.close()
    eval_env.close()
