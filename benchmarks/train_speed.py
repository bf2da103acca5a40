"""End to end: train TS-MP-DQN on PegSquare-v0 with the shipped hyperparams file, then evaluate it.

Prints one JSON line: wall time of ``learn`` (s), primitives per second, and the deterministic success rate on
100 evaluation episodes (seeds 10,000-10,099, never used in training). Run it from two source trees to compare
code versions on the same machine (``PYTHONPATH=<other checkout> python benchmarks/train_speed.py``), at the same
time or one after the other, and read the ratio of the two wall times.

Two cores for one run: ``--n-envs 2`` steps two envs in two processes (SubprocVecEnv) while the learner waits;
``--gradient-steps`` sets the gradient steps per vectorised step (default: as many as primitives collected, so
that the updates per primitive stay those of the one-env run).

    python benchmarks/train_speed.py [--primitives 30000] [--seed 0] [--n-envs 1] [--threads 1]
"""

from __future__ import annotations

import argparse
import inspect
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import peg_envs  # noqa: F401  (registers the ids)
import sb3_hybrid
from sb3_hybrid import TSMPDQN

ENV_ID = "PegSquare-v0"
EVAL_SEEDS = range(10_000, 10_100)


def shipped_hyperparams(env_id: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The algorithm keywords and env kwargs of ``hyperparams/tsmpdqn.yml`` for ``env_id`` (of the tree imported)."""
    path = Path(sb3_hybrid.__file__).parent.parent / "hyperparams" / "tsmpdqn.yml"
    entry = dict(yaml.safe_load(path.read_text())[env_id])
    env_kwargs = entry.pop("env_kwargs", {})
    accepted = inspect.signature(TSMPDQN.__init__).parameters
    return {k: v for k, v in entry.items() if k in accepted and k not in ("policy", "env")}, env_kwargs


def success_rate(model: TSMPDQN, env_kwargs: dict[str, Any]) -> float:
    env = gym.make(ENV_ID, **env_kwargs)
    successes = 0
    for seed in EVAL_SEEDS:
        obs, _ = env.reset(seed=seed)
        done = False
        info: dict[str, Any] = {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += bool(info.get("is_success", False))
    return successes / len(EVAL_SEEDS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--primitives", type=int, default=30_000, help="training budget (primitives)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=1, help="envs stepped in parallel processes (1: no VecEnv processes)")
    parser.add_argument("--gradient-steps", type=int, default=-1, help="per vectorised step; -1: one per primitive collected")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    kwargs, env_kwargs = shipped_hyperparams(ENV_ID)
    vec_cls = SubprocVecEnv if args.n_envs > 1 else DummyVecEnv
    env = make_vec_env(ENV_ID, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs, vec_env_cls=vec_cls)
    model = TSMPDQN("MlpPolicy", env, seed=args.seed, gradient_steps=args.gradient_steps, **kwargs)
    start = time.perf_counter()
    model.learn(args.primitives)
    wall = time.perf_counter() - start
    env.close()
    rate = success_rate(model, env_kwargs)
    print(json.dumps({
        "source": str(Path(sb3_hybrid.__file__).parent.parent),
        "primitives": args.primitives,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "gradient_steps": args.gradient_steps,
        "threads": args.threads,
        "wall_s": round(wall, 1),
        "primitives_per_s": round(args.primitives / wall, 1),
        "gradient_steps_done": int(model._n_updates),
        "success_rate_100": rate,
        "numpy": np.__version__,
    }))


if __name__ == "__main__":
    main()
