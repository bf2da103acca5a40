"""RL Zoo integration: the hybrid algorithms, their Optuna samplers, and this project's default hyperparameters.

After ``pip install "sb3-hybrid[zoo]"`` a start-up hook (:mod:`sb3_hybrid._zoo_hook`) calls the functions
below while RL Zoo imports itself, so ``rl_zoo3 train --algo tsmpdqn --env PegSquare-v0`` works without
``--gym-packages`` or ``--conf-file``. Where start-up files are disabled (``python -S``, some embedded
interpreters), call :func:`register` before RL Zoo parses its arguments, or use the ``sb3-hybrid-zoo``
command (``sb3-hybrid-zoo train --algo tsmpdqn ...``), which takes RL Zoo's sub-commands and arguments.

This is the one module of :mod:`sb3_hybrid` that imports :mod:`peg_envs` (to register its Gymnasium ids).
"""

from __future__ import annotations

import functools
import inspect
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import optuna
import yaml
from torch import nn

import peg_envs  # noqa: F401  (registers the peg-in-hole ids, so no --gym-packages is needed)
from sb3_hybrid.hppo import HPPO
from sb3_hybrid.tsmpdqn import MPDQN, PDQN, TSMPDQN

#: the off-policy algorithms this package adds to RL Zoo's ``ALGOS``, under their ``--algo`` names
OFF_POLICY_ALGORITHMS = {"tsmpdqn": TSMPDQN, "mpdqn": MPDQN, "pdqn": PDQN}

#: every algorithm this package adds to RL Zoo's ``ALGOS``
ALGORITHMS: dict[str, type[Any]] = {**OFF_POLICY_ALGORITHMS, "hppo": HPPO}

#: the toy hybrid-action envs of :mod:`sb3_hybrid.common.envs`, registered under these Gymnasium ids for RL Zoo
TOY_ENV_IDS = {
    "HybridBandit-v0": "sb3_hybrid.common.envs:HybridBanditEnv",
    "HybridFormBandit-v0": "sb3_hybrid.common.envs:HybridFormBanditEnv",
    "HybridReach-v0": "sb3_hybrid.common.envs:HybridReachEnv",
    "HybridMultiDiscreteBandit-v0": "sb3_hybrid.common.envs:HybridMultiDiscreteBanditEnv",
    "HybridMaskedBandit-v0": "sb3_hybrid.common.envs:HybridMaskedBanditEnv",
}


def register_toy_envs() -> None:
    """Register :data:`TOY_ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, entry_point in TOY_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_toy_envs()

#: hidden layers a trial may pick (the paper's network is "paper": two layers of 128)
NET_ARCHS = {"small": [64, 64], "paper": [128, 128], "medium": [256, 256]}

#: activation functions a trial may pick
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


def hyperparams_dir() -> Path:
    """The folder of this project's RL Zoo YAML files: inside the installed package, else the source tree's."""
    packaged = Path(__file__).parent / "hyperparams"
    return packaged if packaged.is_dir() else Path(__file__).parent.parent / "hyperparams"


@functools.cache
def _entries(path: Path) -> frozenset[str]:
    with open(path) as file:
        return frozenset(yaml.safe_load(file) or {})


def hyperparams_file(algo: str, env_id: str) -> Path | None:
    """This project's YAML file for ``algo`` if it has an entry for ``env_id``, else ``None``.

    :param algo: RL Zoo algorithm name (``tsmpdqn``, ``dqn``, ...)
    :param env_id: Gymnasium id
    """
    path = hyperparams_dir() / f"{algo}.yml"
    if path.is_file() and env_id in _entries(path):
        return path
    return None


def default_config(algo: str, env_id: str, zoo_config: str) -> str:
    """The hyperparameter file RL Zoo should read when the user gave no ``--conf-file``.

    Ours wins for the envs it has an entry for (for any algorithm, so ``dqn`` on a peg id takes our
    ``dqn.yml`` while ``dqn`` on CartPole keeps the zoo's). For our own algorithms, which the zoo has no file
    for, ours is also used for other envs, so that the error names the file to add an entry to.

    :param algo: RL Zoo algorithm name
    :param env_id: Gymnasium id
    :param zoo_config: the file RL Zoo picked
    """
    ours = hyperparams_file(algo, env_id)
    if ours is not None:
        return str(ours)
    fallback = hyperparams_dir() / f"{algo}.yml"
    if algo in ALGORITHMS and not Path(zoo_config).is_file() and fallback.is_file():
        return str(fallback)
    return zoo_config


def convert_hybrid_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn the raw parameters of a trial (``trial.params``) into constructor arguments.

    RL Zoo calls this through ``HYPERPARAMS_CONVERTER`` to re-create the arguments of a stored trial
    (``--storage ... --study-name ... --trial-id``), so it must accept exactly what the samplers suggest.

    :param sampled_params: parameter name -> suggested value
    :return: keyword arguments of :class:`~sb3_hybrid.TSMPDQN`
    """
    hyperparams = dict(sampled_params)
    hyperparams["gamma"] = 1 - hyperparams.pop("one_minus_gamma")
    hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    # One gradient step per collected primitive, as in the paper's Algorithm 1.
    hyperparams["gradient_steps"] = hyperparams["train_freq"]
    hyperparams["policy_kwargs"] = {
        "net_arch": NET_ARCHS[hyperparams.pop("net_arch")],
        "activation_fn": ACTIVATIONS[hyperparams.pop("activation_fn")],
    }
    return hyperparams


def _suggest_common(trial: optuna.Trial) -> dict[str, Any]:
    return {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.001, 0.1, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "actor_learning_rate": trial.suggest_float("actor_learning_rate", 1e-6, 1e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 8),
        "buffer_size": trial.suggest_categorical("buffer_size", [10_000, 50_000, 100_000]),
        "tau": trial.suggest_float("tau", 0.001, 0.05, log=True),
        "train_freq": trial.suggest_int("train_freq", 1, 8),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.01, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(ACTIVATIONS)),
    }


def sample_tsmpdqn_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for TS-MP-DQN: the MP-DQN search space plus the smoothing noise and the policy delay.

    The arguments are RL Zoo's sampler signature; ``n_actions`` (0 for a hybrid space) and ``n_envs`` are
    not used.

    :param trial: the Optuna trial
    :param n_actions: unused
    :param n_envs: unused
    :param additional_args: unused (HER is not searched)
    :return: keyword arguments of :class:`~sb3_hybrid.TSMPDQN`
    """
    sampled = _suggest_common(trial)
    sampled["policy_noise_initial"] = trial.suggest_float("policy_noise_initial", 0.0, 0.5)
    sampled["policy_delay"] = trial.suggest_int("policy_delay", 1, 3)
    return convert_hybrid_params(sampled)


def sample_mpdqn_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for MP-DQN and P-DQN (no smoothing noise to search).

    :param trial: the Optuna trial
    :param n_actions: unused
    :param n_envs: unused
    :param additional_args: unused
    :return: keyword arguments of :class:`~sb3_hybrid.MPDQN`
    """
    return convert_hybrid_params(_suggest_common(trial))


#: RL Zoo's on-policy net_arch choices, for HPPO (``dict(pi=..., vf=...)``)
HPPO_NET_ARCHS = {"tiny": [64], "small": [64, 64], "medium": [256, 256]}


def convert_hppo_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn the raw parameters of an HPPO trial (``trial.params``) into constructor arguments (RL Zoo's
    ``HYPERPARAMS_CONVERTER`` for ``--trial-id``).

    :param sampled_params: parameter name -> suggested value
    :return: keyword arguments of :class:`~sb3_hybrid.HPPO`
    """
    hyperparams = dict(sampled_params)
    hyperparams["gamma"] = 1 - hyperparams.pop("one_minus_gamma")
    hyperparams["gae_lambda"] = 1 - hyperparams.pop("one_minus_gae_lambda")
    hyperparams["n_steps"] = 2 ** hyperparams.pop("n_steps_pow")
    hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    net_arch = HPPO_NET_ARCHS[hyperparams.pop("net_arch")]
    hyperparams["policy_kwargs"] = {
        "net_arch": {"pi": net_arch, "vf": net_arch},
        "activation_fn": ACTIVATIONS[hyperparams.pop("activation_fn")],
        "share_encoder": hyperparams.pop("share_encoder"),
    }
    return hyperparams


def sample_hppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for HPPO: RL Zoo's PPO search space, plus the choice of a shared or separate actor encoder.

    :param trial: the Optuna trial
    :param n_actions: unused
    :param n_envs: unused (the minibatch, at most 256, never exceeds the rollout of at least 256 steps per env)
    :param additional_args: unused
    :return: keyword arguments of :class:`~sb3_hybrid.HPPO`
    """
    sampled = {
        # a rollout of at least 256 steps per env, so that every minibatch size (at most 256) fits in it
        "n_steps_pow": trial.suggest_int("n_steps_pow", 8, 11),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 4, 8),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.0001, 0.1, log=True),
        "one_minus_gae_lambda": trial.suggest_float("one_minus_gae_lambda", 0.001, 0.2, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 0.1, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "max_grad_norm": trial.suggest_categorical("max_grad_norm", [0.3, 0.5, 1.0, 5.0]),
        "net_arch": trial.suggest_categorical("net_arch", list(HPPO_NET_ARCHS)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(ACTIVATIONS)),
        "share_encoder": trial.suggest_categorical("share_encoder", [True, False]),
    }
    return convert_hppo_params(sampled)


SAMPLERS = {
    "tsmpdqn": sample_tsmpdqn_params,
    "mpdqn": sample_mpdqn_params,
    "pdqn": sample_mpdqn_params,
    "hppo": sample_hppo_params,
}

#: the converter of each sampler's raw trial parameters (RL Zoo's ``HYPERPARAMS_CONVERTER``)
CONVERTERS = {**dict.fromkeys(OFF_POLICY_ALGORITHMS, convert_hybrid_params), "hppo": convert_hppo_params}


def register_algorithms(utils_module: ModuleType) -> None:
    """Add our algorithms to ``rl_zoo3.utils.ALGOS`` (the dict ``--algo`` choices are read from).

    :param utils_module: the module ``rl_zoo3.utils``
    """
    utils_module.ALGOS.update(ALGORITHMS)


def register_samplers(hyperparams_opt_module: ModuleType) -> None:
    """Add our samplers and converters to ``rl_zoo3.hyperparams_opt`` (used by ``-optimize`` and ``--trial-id``).

    :param hyperparams_opt_module: the module ``rl_zoo3.hyperparams_opt``
    """
    hyperparams_opt_module.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    hyperparams_opt_module.HYPERPARAMS_CONVERTER.update(CONVERTERS)


def patch_experiment_manager(exp_manager_module: ModuleType) -> None:
    """Make ``ExperimentManager`` read our hyperparameter files by default and evaluate on the env it trains on.

    RL Zoo builds the path of its own file in ``__init__`` from the package folder, with no setting to point
    elsewhere, so ``__init__`` is wrapped: a ``--conf-file`` the user gives is left alone (see
    :func:`default_config`).

    RL Zoo 2.9 also builds its evaluation envs (``--eval-freq``, and every ``-optimize`` trial) without the
    ``env_kwargs`` of the hyperparameter file when none are given on the command line: it copies the command
    line's before reading the file. A model trained on ``PegSquareVelocity-v0`` with the file's 4-D twist then
    failed its first evaluation on the default 6-D one, and a file's horizon or reward setting was silently not
    the one evaluated. ``_preprocess_hyperparams`` is wrapped to give the evaluation envs the training envs'
    keywords unless ``--eval-env-kwargs`` was given.

    :param exp_manager_module: the module ``rl_zoo3.exp_manager``
    """
    manager = exp_manager_module.ExperimentManager
    original_init = manager.__init__
    if getattr(original_init, "_sb3_hybrid_patched", False):
        return
    signature = inspect.signature(original_init)
    original_preprocess = manager._preprocess_hyperparams

    @functools.wraps(original_init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        original_init(self, *args, **kwargs)
        if signature.bind(self, *args, **kwargs).arguments.get("config") is None:
            self.config = default_config(self.algo, self.env_name.gym_id, self.config)

    @functools.wraps(original_preprocess)
    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        processed = original_preprocess(self, hyperparams)
        if getattr(self, "_eval_env_kwargs_args", None) is None:
            self.eval_env_kwargs = self.env_kwargs
        return processed

    __init__._sb3_hybrid_patched = True  # type: ignore[attr-defined]
    manager.__init__ = __init__
    manager._preprocess_hyperparams = _preprocess_hyperparams


def register() -> None:
    """Register everything with RL Zoo explicitly (idempotent); the start-up hook makes this unnecessary."""
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    register_algorithms(rl_zoo3.utils)
    register_samplers(rl_zoo3.hyperparams_opt)
    patch_experiment_manager(rl_zoo3.exp_manager)


def main() -> None:
    """The ``sb3-hybrid-zoo`` command: :func:`register`, then RL Zoo's ``rl_zoo3`` command with the same arguments."""
    register()
    from rl_zoo3.cli import main as zoo_main

    if len(sys.argv) < 2:
        sys.exit("usage: sb3-hybrid-zoo {train,enjoy,plot_train,plot_from_file,all_plots} [RL Zoo arguments]")
    zoo_main()


if __name__ == "__main__":
    main()
