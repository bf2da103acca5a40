"""RL Zoo's reading of a method's hyperparams file, the env pipeline built from it, ``sb3_hybrid.fine_tune`` and
the one-thread setting of every run.

Everything heavy (RL Zoo, SB3, gym, torch) is imported inside the functions, so that ``--dry-run`` and
``--report`` start fast. Other modules call ``zoo.load_fine_tune`` and ``zoo.set_one_thread`` through the module,
so that a test can replace them in one place.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .cells import HORIZON_KEYWORD, METHODS, Method, Settings

#: the env keyword of the reward to go's discount (peg_envs.task.PegTask)
DISCOUNT_KEYWORD = "reward_to_go_discount"


def register_zoo() -> None:
    import sb3_hybrid.zoo

    sb3_hybrid.zoo.register()  # idempotent; the start-up hook may have done it already


def load_fine_tune() -> tuple[Callable[..., Any] | None, str]:
    """``sb3_hybrid.fine_tune`` if it can be imported, else ``None`` and why."""
    try:
        import sb3_hybrid

        return sb3_hybrid.fine_tune, ""  # type: ignore[attr-defined]
    except (ImportError, AttributeError) as error:
        return None, f"sb3_hybrid.fine_tune is not importable yet ({type(error).__name__}: {error})"


@dataclasses.dataclass
class ZooSetup:
    """What RL Zoo makes of one entry of a hyperparams file, plus the horizon."""

    algo_class: Any
    hyperparams: dict[str, Any]  # constructor arguments (schedules, policy_kwargs etc. already converted)
    saved_hyperparams: dict[str, Any]  # the entry as written in the file
    env_kwargs: dict[str, Any]
    monitor_kwargs: dict[str, Any]
    env_wrapper: Callable[..., Any] | None
    vec_env_wrapper: Callable[..., Any] | None
    callbacks: list[Any]
    normalize: bool
    normalize_kwargs: dict[str, Any]
    frame_stack: int | None
    n_envs: int
    config: Path
    manager: Any


def zoo_setup(spec: Method, horizon: int, settings: Settings, overrides: dict[str, Any] | None = None) -> ZooSetup:
    """Read ``hyperparams/<algo>.yml`` for the square env through RL Zoo's own preprocessing.

    RL Zoo's ``ExperimentManager`` reads and converts the entry (eval of ``policy_kwargs``, ``monitor_kwargs``
    and ``normalize`` strings, schedules, wrappers, callbacks, ``n_envs``, ``frame_stack``) exactly as
    ``rl_zoo3 train`` would; we only stop before it builds envs, and build them ourselves so that the same
    pipeline can wrap the triangle and pentagon for direct transfer. Only ``n_timesteps`` is replaced (by the
    budget) and ``env_kwargs`` gets the horizon; a method's reward settings (``Method.reward_from``: sac.yml's
    ``env_wrapper`` and ``reward_to_go_discount``, or neither) and its own ``overrides`` replace the file's entries as
    RL Zoo's ``-params`` does, and so does ``overrides`` here (benchmarks/baseline_pilots.py uses it).
    """
    register_zoo()
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS

    import sb3_hybrid.zoo

    config = sb3_hybrid.zoo.hyperparams_dir() / f"{spec.zoo_algo}.yml"
    if not config.is_file():
        raise FileNotFoundError(f"{config} is missing: method {spec.name} reads its hyperparameters from it")
    env_id = spec.env_id("square")
    reward = reward_settings(spec)
    custom = {**({"env_wrapper": reward["env_wrapper"]} if reward else {}), **dict(spec.overrides), **(overrides or {})}
    with tempfile.TemporaryDirectory(prefix="paper_table_zoo_") as tmp:
        manager = ExperimentManager(argparse.Namespace(), spec.zoo_algo, env_id, tmp, config=str(config),
                                    n_timesteps=settings.steps(spec, settings.budget), eval_freq=-1, verbose=0,
                                    hyperparams=custom or None)
        hyperparams, saved = manager.read_hyperparameters()
        hyperparams, env_wrapper, callbacks, vec_env_wrapper = manager._preprocess_hyperparams(hyperparams)
    env_kwargs = dict(manager.env_kwargs)
    if not spec.counts_primitives and "max_steps" in env_kwargs:
        raise ValueError(f"{config.name} sets env_kwargs max_steps for {env_id}: the step limit must follow the "
                         f"horizon (PegVelocityEnv derives it from {HORIZON_KEYWORD}); remove max_steps")
    env_kwargs[HORIZON_KEYWORD] = horizon
    if reward:
        if reward[DISCOUNT_KEYWORD] is None:
            env_kwargs.pop(DISCOUNT_KEYWORD, None)
        else:
            env_kwargs[DISCOUNT_KEYWORD] = reward[DISCOUNT_KEYWORD]
    if spec.scaled_smoothing:
        # The file decays sigma over 10,000 episodes; this budget gives about budget / H (more when successes
        # end episodes early), so the scaled variant reaches sigma_final within the run.
        hyperparams["policy_noise_decay_episodes"] = max(1, settings.budget // horizon)
    return ZooSetup(ALGOS[spec.zoo_algo], hyperparams, dict(saved), env_kwargs, dict(manager.monitor_kwargs),
                    env_wrapper, vec_env_wrapper, callbacks, bool(manager.normalize), dict(manager.normalize_kwargs),
                    manager.frame_stack, int(manager.n_envs), config, manager)


def reward_settings(spec: Method) -> dict[str, Any] | None:
    """The reward settings ``spec.reward_from`` names: ``{"env_wrapper": [...] or None, "reward_to_go_discount":
    value or None}`` (None: the env's default), read from the file; None when the method keeps its own file's.

    ``"sac"`` takes sac.yml's square entry as it stands, so a change there reaches the shaped primitive methods too.
    Its wrappers are defined per env step and its potential per cm of the tip's distance to the nominal goal, so they
    apply to any peg env as they are: ScaleReward scales every reward, PotentialShaping pays the same reward per cm of
    progress whatever a step is (a primitive or a 0.3 s twist), and the reward to go is discounted per step left at
    the file's value, which is every shipped file's gamma (0.95 per primitive or per velocity step).
    """
    if spec.reward_from is None:
        return None
    if spec.reward_from == "env":
        return {"env_wrapper": None, DISCOUNT_KEYWORD: None}
    if spec.reward_from != "sac":
        raise ValueError(f"method {spec.name}: reward_from is None, 'sac' or 'env', got {spec.reward_from!r}")
    import yaml

    import sb3_hybrid.zoo

    continuous = METHODS["continuous"]
    entry = yaml.safe_load((sb3_hybrid.zoo.hyperparams_dir() / f"{continuous.zoo_algo}.yml").read_text())[
        continuous.env_id("square")]
    return {"env_wrapper": entry.get("env_wrapper"), DISCOUNT_KEYWORD: (entry.get("env_kwargs") or {}).get(DISCOUNT_KEYWORD)}


def make_venv(setup: ZooSetup, env_id: str, n_envs: int, seed: int | None, *, evaluation: bool,
              monitor_dir: str | None = None) -> Any:
    """The env pipeline of RL Zoo's ``create_envs`` (Monitor, env wrapper, VecEnv wrapper, VecNormalize,
    frame stacking) around any env id, so a square model sees the triangle through the same wrappers."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    spec = gym.spec(env_id)

    def make_env(**kwargs: Any) -> gym.Env:
        return spec.make(**kwargs)

    env = make_vec_env(make_env, n_envs=n_envs, seed=seed, env_kwargs=setup.env_kwargs, monitor_dir=monitor_dir,
                       wrapper_class=setup.env_wrapper, vec_env_cls=DummyVecEnv, monitor_kwargs=setup.monitor_kwargs)
    if setup.vec_env_wrapper is not None:
        env = setup.vec_env_wrapper(env)
    if setup.normalize:
        kwargs = dict(setup.normalize_kwargs)
        if evaluation:
            kwargs.update(norm_reward=False, training=False)
        env = VecNormalize(env, **kwargs)
    if setup.frame_stack is not None:
        env = VecFrameStack(env, setup.frame_stack)
    return env


def committed_eval_venv(setup: ZooSetup, model_path: Path, env_id: str) -> Any:
    """The evaluation VecEnv of ``env_id`` for the committed model at ``model_path`` (its normalisation, if any)."""
    return load_normalization(setup, model_path, make_venv(setup, env_id, 1, None, evaluation=True))


def sync_normalization(source: Any, target: Any) -> None:
    from stable_baselines3.common.vec_env import sync_envs_normalization

    sync_envs_normalization(source, target)


def load_normalization(setup: ZooSetup, model_path: Path, venv: Any) -> Any:
    if not setup.normalize:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    stats = model_path.with_name(f"{model_path.stem}.vecnormalize.pkl")
    loaded = VecNormalize.load(str(stats), venv.venv)
    loaded.training, loaded.norm_reward = venv.training, venv.norm_reward
    return loaded


def set_one_thread() -> None:
    """One torch thread per process: runs share 2 cores, and extra intra-op threads only oversubscribe them."""
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)
