"""Transfer learned insertion primitives from the square peg to the triangle and pentagon pegs.

The full route of the paper's section "Transfer to Different Peg Shapes" (Zhang et al., ICRA 2022):

1. train TS-MP-DQN on ``PegSquare-v0``;
2. direct transfer: evaluate that model, unchanged, on ``PegTriangle-v0`` and ``PegPentagon-v0``;
3. fine-tune a copy of it on each of them with :func:`sb3_hybrid.fine_tune` (a fresh actor trained against
   the frozen Q-networks, then both), and evaluate again.

Usage::

    python examples/transfer.py            # 30k primitives on the square, 2k + 8k per target
    python examples/transfer.py --quick    # a tiny budget that only shows the route works (seconds)

The same from RL Zoo's command line::

    rl_zoo3 train --algo tsmpdqn --env PegSquare-v0 -n 30000
    rl_zoo3 train --algo tsmpdqn --env PegTriangle-v0 -i logs/tsmpdqn/PegSquare-v0_1/PegSquare-v0.zip \\
        -n 10000 -params fine_tune_actor_steps:2000
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import gymnasium as gym
import torch as th

import peg_envs  # noqa: F401  (registers the peg-in-hole ids)
from sb3_hybrid import TSMPDQN, fine_tune

SOURCE = "PegSquare-v0"
TARGETS = ("PegTriangle-v0", "PegPentagon-v0")


def success_rate(model: TSMPDQN, env_id: str, episodes: int, max_primitives: int, seed: int) -> float:
    """Fraction of ``episodes`` deterministic episodes on ``env_id`` that end with ``info["is_success"]``.

    :param model: the policy to evaluate
    :param env_id: the peg task
    :param episodes: number of episodes
    :param max_primitives: the horizon H
    :param seed: seed of the first episode (the episodes are seeded seed, seed + 1, ...)
    :return: the success rate in [0, 1]
    """
    env = gym.make(env_id, max_primitives=max_primitives)
    successes = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += bool(info.get("is_success", False))
    env.close()
    return successes / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny budget: checks the route, learns nothing")
    parser.add_argument("--train-steps", type=int, default=30_000, help="primitives of training on the square peg")
    parser.add_argument("--actor-steps", type=int, default=2_000, help="primitives of the actor-only phase per target")
    parser.add_argument("--critic-steps", type=int, default=8_000, help="primitives of the phase that trains both")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per task (the paper: 100)")
    parser.add_argument("--max-primitives", type=int, default=20, help="the horizon H (the paper: 10 or 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="folder for the models (default: a temporary one)")
    args = parser.parse_args()
    kwargs: dict = {}
    if args.quick:
        args.train_steps, args.actor_steps, args.critic_steps, args.episodes, args.max_primitives = 48, 24, 16, 2, 4
        kwargs = {"learning_starts": 8, "batch_size": 8, "policy_kwargs": {"net_arch": [32, 32]}}
    th.set_num_threads(1)  # small networks: more threads only contend for the cores (see docs/guide/rl_zoo.md)

    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch)
        out.mkdir(parents=True, exist_ok=True)
        env_kwargs = {"max_primitives": args.max_primitives}

        print(f"1. training TS-MP-DQN on {SOURCE} for {args.train_steps} primitives")
        model = TSMPDQN("MlpPolicy", gym.make(SOURCE, **env_kwargs), seed=args.seed, **kwargs)
        model.learn(args.train_steps)
        model.save(out / "square.zip")

        results = {SOURCE: {"direct": success_rate(model, SOURCE, args.episodes, args.max_primitives, 10_000)}}
        for target in TARGETS:
            print(f"2. direct transfer to {target}")
            # The first strategy: the square model, unchanged, on the new peg (same spaces, so load accepts the env).
            direct = TSMPDQN.load(out / "square.zip", env=gym.make(target, **env_kwargs))
            results[target] = {"direct": success_rate(direct, target, args.episodes, args.max_primitives, 10_000)}

            print(f"3. fine-tuning on {target}: {args.actor_steps} actor-only + {args.critic_steps} primitives")
            fine_tune(direct, gym.make(target, **env_kwargs), args.actor_steps, args.critic_steps)
            direct.save(out / f"{target}.zip")
            results[target]["fine-tuned"] = success_rate(direct, target, args.episodes, args.max_primitives, 10_000)

    print(f"\nsuccess rate over {args.episodes} episodes (H = {args.max_primitives}):")
    print(f"{'task':<16} {'direct':>8} {'fine-tuned':>11}")
    for task, rates in results.items():
        tuned = f"{rates['fine-tuned']:.0%}" if "fine-tuned" in rates else "-"
        print(f"{task:<16} {rates['direct']:>8.0%} {tuned:>11}")


if __name__ == "__main__":
    main()
