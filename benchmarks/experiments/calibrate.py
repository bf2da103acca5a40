"""``--calibrate``: remeasure the plan's time constants and the mean primitive duration, one torch thread."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from . import zoo
from .cells import HORIZON_KEYWORD, METHODS, Settings


def calibrate(settings: Settings, steps: int) -> None:
    """Measure the time constants and the mean primitive duration with one thread, and print them."""
    zoo.set_one_thread()
    import gymnasium as gym

    import peg_envs  # noqa: F401

    horizon: dict[str, Any] = {HORIZON_KEYWORD: 20}
    env = gym.make("PegSquare-v0", **horizon)
    env.action_space.seed(0)
    env.reset(seed=0)
    durations = []
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        durations.append(float(info["duration"]))
        if terminated or truncated:
            env.reset()
    env.close()
    duration = float(np.mean(durations))
    print(f"mean primitive duration under random actions: {duration:.3f} s (1000 primitives)", flush=True)
    settings = dataclasses.replace(settings, primitive_duration_s=duration)
    train, evaluation = {}, {}
    for name in ("tsmpdqn", "mpdqn", "discrete", "continuous"):
        spec = METHODS[name]
        setup = zoo.zoo_setup(spec, 20, settings)
        venv = zoo.make_venv(setup, spec.env_id("square"), setup.n_envs, 0, evaluation=False)
        hyperparams = setup.manager._preprocess_action_noise(dict(setup.hyperparams), setup.saved_hyperparams, venv)
        model = setup.algo_class(env=venv, seed=0, verbose=0, device="cpu", **hyperparams)
        warmup = int(hyperparams.get("learning_starts", getattr(model, "learning_starts", 0))) + 50
        model.learn(warmup)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        train[name] = (time.perf_counter() - start) / steps * 1000
        # Evaluation cost is the env's (the policy's forward pass is negligible) and grows with the robot time
        # of the actions; an untrained policy repeats one action (often one stopped by contact at once), so the
        # env is timed under random actions, which span the primitives' durations.
        eval_env = zoo.make_venv(setup, spec.env_id("square"), 1, None, evaluation=True)
        eval_env.seed(0)
        eval_env.action_space.seed(0)
        eval_env.reset()
        n_steps, start = 0, time.perf_counter()
        while n_steps < 300:
            eval_env.step([eval_env.action_space.sample()])
            n_steps += 1
        evaluation[name] = (time.perf_counter() - start) / n_steps * 1000
        print(f"{name}: train {train[name]:.1f} s / 1000 steps, evaluation {evaluation[name]:.1f} s / 1000 steps", flush=True)
        venv.close()
        eval_env.close()
    print("paste into benchmarks/experiments/plan.py:")
    print(f"TRAIN_S_PER_1000 = {{{', '.join(f'{k!r}: {v:.1f}' for k, v in train.items())}}}")
    print(f"EVAL_S_PER_1000 = {{{', '.join(f'{k!r}: {v:.1f}' for k, v in evaluation.items())}}}")
    print("and into benchmarks/experiments/cells.py:")
    print(f"PRIMITIVE_DURATION_S = {duration:.2f}")
