"""The exploratory SAC runs on PegSquareVelocity-v0 recorded in results/baselines/sac_exploration.txt.

SB3 SAC with sac.yml's values, training seed 100, evaluation seeds 40000-40009 (every 10,000 steps) and
40000-40029 (final); the model is saved as results/baselines/<name>.zip (ignored by git). Arguments, in order:

    name steps gamma axes shaping_scale [buffer_size [shaping_gamma [reward_to_go_discount [reward_scale]]]]

``axes``: ``6`` (the full twist), ``4`` (vx vy vz wz) or ``3`` (vx vy vz); ``shaping_scale``: potential-based
shaping per cm of progress, 0 for none. Run F, the one that learned:

    python benchmarks/baselines/sac_exploration.py F_scaled_4d 60000 0.95 4 1.0 10000 1.0 0.95 0.001

Its wrappers are now env keywords and yml entries (rotation_axes, reward_to_go_discount, ScaleReward,
PotentialShaping); benchmarks/baseline_pilots.py's variant shaped_scaled_4d reruns it through the table's pipeline.
"""

from __future__ import annotations

import collections
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

import peg_envs  # noqa: F401  (registers the ids)
from peg_envs.wrappers import PotentialShaping, ScaleReward

OUT_DIR = Path(__file__).resolve().parents[2] / "results" / "baselines"
SEED = 100
EVAL_SEED_BASE = 40_000
KEEP = {"6": [0, 1, 2, 3, 4, 5], "4": [0, 1, 2, 5], "3": [0, 1, 2]}


class Axes(gym.ActionWrapper):
    """Act on the twist components in ``keep`` only; the others are 0."""

    def __init__(self, env: gym.Env, keep: list[int]) -> None:
        super().__init__(env)
        self.keep = keep
        self.action_space = gym.spaces.Box(-1, 1, (len(keep),), np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        full = np.zeros(6, np.float32)
        full[self.keep] = action
        return full


class DiscountedToGo(gym.Wrapper):
    """The success reward paid as its reward to go discounted at ``gamma`` instead of once per step left."""

    def __init__(self, env: gym.Env, gamma: float) -> None:
        super().__init__(env)
        self.gamma = gamma

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info["is_success"]:
            task: Any = self.env.unwrapped
            left = task.max_steps - task._n_primitives
            reward = reward / (1 + left) * (1 - self.gamma ** (left + 1)) / (1 - self.gamma)
        return obs, reward, terminated, truncated, info


class Run:
    """One run's settings, read from the positional arguments."""

    def __init__(self, args: Sequence[str]) -> None:
        self.name, self.steps, self.gamma = args[0], int(args[1]), float(args[2])
        self.keep, self.shaping_scale = KEEP[args[3]], float(args[4])
        self.buffer_size = int(args[5]) if len(args) > 5 else 10_000
        self.shaping_gamma = float(args[6]) if len(args) > 6 else self.gamma
        self.to_go_discount = float(args[7]) if len(args) > 7 else 1.0
        self.reward_scale = float(args[8]) if len(args) > 8 else 1.0

    def make_env(self, shaped: bool = True) -> gym.Env:
        env: gym.Env = gym.make("PegSquareVelocity-v0")
        if self.to_go_discount < 1.0:
            env = DiscountedToGo(env, self.to_go_discount)
        if self.reward_scale != 1.0:
            env = ScaleReward(env, self.reward_scale)
        if self.shaping_scale > 0 and shaped:
            env = PotentialShaping(env, scale=self.shaping_scale, gamma=self.shaping_gamma)
        return Axes(env, self.keep)

    def evaluate(self, model: BaseAlgorithm, n: int) -> float:
        """Deterministic success on the unshaped env, seeds EVAL_SEED_BASE + i."""
        env, successes = self.make_env(shaped=False), 0
        for i in range(n):
            obs, _ = env.reset(seed=EVAL_SEED_BASE + i)
            while True:
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
            successes += info["is_success"]
        return successes / n


class Log(BaseCallback):
    """Every 10,000 steps: training success of the last 50 episodes, a 10-episode evaluation, how episodes ended."""

    def __init__(self, run: Run) -> None:
        super().__init__()
        self.run = run
        self.ends: collections.Counter[str] = collections.Counter()
        self.successes: list[bool] = []
        self.start = time.time()

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"]):
            if done:
                detail = info.get("detail", "")
                kind = "success" if info["is_success"] else info["exit_reason"] + (":" + detail.split()[1] if detail else "")
                self.ends[kind] += 1
                self.successes.append(info["is_success"])
                if "left" in kind and self.ends[kind] <= 3:
                    print("  left:", detail, "after", info["n_primitives"], "steps", flush=True)
        if self.num_timesteps % 10_000 == 0:
            rate = self.run.evaluate(self.model, 10)
            train_rate = np.mean(self.successes[-50:]) if self.successes else 0
            print(f"{self.run.name} {self.num_timesteps} train_succ_last50={train_rate:.2f} eval={rate:.2f} "
                  f"ends={dict(self.ends)} {time.time() - self.start:.0f}s", flush=True)
            self.ends.clear()
        return True


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 5:
        print(__doc__, file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    run = Run(args)
    model = SAC("MlpPolicy", run.make_env(), learning_rate=3e-4, buffer_size=run.buffer_size, batch_size=128,
                gamma=run.gamma, learning_starts=1000, tau=0.005, ent_coef="auto",
                policy_kwargs=dict(net_arch=[128, 128], activation_fn=torch.nn.ReLU),
                replay_buffer_kwargs=dict(handle_timeout_termination=False), seed=SEED, verbose=0)
    model.learn(run.steps, callback=Log(run))
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    model.save(OUT_DIR / f"{run.name}.zip")
    print(run.name, "final eval 30:", run.evaluate(model, 30))
    return 0


if __name__ == "__main__":
    sys.exit(main())
