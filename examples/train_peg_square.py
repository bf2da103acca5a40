"""Train TS-MP-DQN on the square peg-in-hole task from Python, with a progress bar, then evaluate it.

TS-MP-DQN's defaults are the paper's values and those of ``hyperparams/tsmpdqn.yml`` (two ReLU layers of 128,
batch 128, replay memory 10,000, gamma 0.95, smoothing sigma 0.2 decaying over 10,000 episodes); the horizon is
H = 20 primitives per episode. Evaluation is deterministic, on seeds the training never used.

Usage::

    python examples/train_peg_square.py                 # 30,000 primitives
    python examples/train_peg_square.py --quick         # 300 primitives and 3 evaluation episodes (seconds)
    python examples/train_peg_square.py --primitives 200000 --save tsmpdqn_peg_square   # the yml's full budget

``python benchmarks/train_speed.py --seed 0`` times the same setup (30,000 primitives, one thread) and prints its
deterministic success on 100 evaluation episodes.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import peg_envs  # noqa: F401  (registers PegSquare-v0 and the other peg-in-hole ids)
from sb3_hybrid import TSMPDQN

ENV_ID = "PegSquare-v0"
EVAL_SEED = 10_000  # evaluation episodes are seeded 10,000, 10,001, ...: never seen in training


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a tiny budget that only shows the route works")
    parser.add_argument("--primitives", type=int, default=30_000, help="training budget, in primitives (env steps)")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save", help="where to save the model (.zip)")
    args = parser.parse_args()
    if args.quick:
        args.primitives, args.episodes = 300, 3
    th.set_num_threads(1)  # small networks: more threads only contend for the cores the simulation needs

    env = gym.make(ENV_ID, max_primitives=20)
    # The truncation after 20 primitives ends the episode for the learner too, as the env's reward to go on success
    # assumes (docs/envs/peg_in_hole.md, "Reward to go"); hyperparams/tsmpdqn.yml sets the same.
    model = TSMPDQN("MlpPolicy", env, seed=args.seed, replay_buffer_kwargs=dict(handle_timeout_termination=False))
    start = time.perf_counter()
    model.learn(args.primitives, progress_bar=True)
    print(f"trained {args.primitives} primitives in {time.perf_counter() - start:.0f} s")
    if args.save:
        model.save(args.save)
        print(f"saved {args.save}")

    eval_env = Monitor(gym.make(ENV_ID, max_primitives=20))
    eval_env.reset(seed=EVAL_SEED)  # seeds this and the following episodes
    successes: list[bool] = []

    def record(local_vars: dict, _globals: dict) -> None:
        if local_vars["done"]:
            successes.append(bool(local_vars["info"].get("is_success", False)))

    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=args.episodes, deterministic=True,
                                     callback=record)
    print(f"{ENV_ID}: deterministic success {sum(successes)}/{len(successes)}, mean return {mean_return:.0f}")


if __name__ == "__main__":
    main()
