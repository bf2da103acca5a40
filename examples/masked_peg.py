"""Invalid-action masking on the square peg: forbid the insertion primitive until the peg has touched something.

:class:`InsertionAfterContact` is a small Gymnasium wrapper (it edits no peg_envs module): ``action_masks()`` is
``[True, True, contact]`` over (translation, rotation, insertion), where ``contact`` turns on once a primitive of the
episode has exited on its force limit (``info["exit_reason"] == "force"``) and stays on until the next reset. Each
step's info also carries the mask of the state it ended in (``info["action_mask"]``), which the off-policy algorithms
store for the Q target at the end of an episode. Any algorithm of sb3-hybrid reads the mask (sb3-contrib's
``action_masks()`` convention); an insertion before contact is then never executed, nor bootstrapped.

The script trains the same algorithm with and without the mask on the same seed and budget, then evaluates both
deterministically (the masked model with its masks, through sb3-contrib's masked ``evaluate_policy`` when installed)
and prints the success rates, the mean returns and how many insertions were tried before any contact.

Usage::

    python examples/masked_peg.py --quick                        # 200 primitives, 3 evaluation episodes (seconds)
    python examples/masked_peg.py --algo tsmpdqn --primitives 10000 --episodes 50
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor

import peg_envs  # noqa: F401  (registers PegSquare-v0)
from sb3_hybrid import HPPO, TSMPDQN

ENV_ID = "PegSquare-v0"
EVAL_SEED = 10_000
INSERTION = 2


class InsertionAfterContact(gym.Wrapper):
    """Masks the insertion primitive (k = 2) until a primitive of the episode has exited on contact force.

    :param env: a peg env with the hybrid primitive actions (translation, rotation, insertion)
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.contact = False
        #: insertions attempted before any contact, over the wrapper's life (0 whenever the mask is used)
        self.insertions_before_contact = 0

    def action_masks(self) -> np.ndarray:
        """``[translation, rotation, insertion]``: the insertion only after a contact."""
        return np.array([True, True, self.contact])

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.contact = False
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "action_mask": self.action_masks()}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if int(action[0]) == INSERTION and not self.contact:
            self.insertions_before_contact += 1
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.contact = self.contact or info.get("exit_reason") == "force"
        return obs, float(reward), terminated, truncated, {**info, "action_mask": self.action_masks()}


def make_env(masked: bool) -> Monitor:
    """PegSquare-v0 (20 primitives per episode), in a Monitor, with or without the mask.

    :param masked: whether the env defines ``action_masks()``
    """
    env = gym.make(ENV_ID, max_primitives=20)
    wrapped = InsertionAfterContact(env) if masked else _Unmasked(env)
    return Monitor(wrapped, info_keywords=("is_success",))


class _Unmasked(gym.Wrapper):
    """Counts the insertions tried before contact, and defines no ``action_masks()``.

    :param env: a peg env with the hybrid primitive actions
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.contact = False
        self.insertions_before_contact = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.contact = False
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if int(action[0]) == INSERTION and not self.contact:
            self.insertions_before_contact += 1
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.contact = self.contact or info.get("exit_reason") == "force"
        return obs, float(reward), terminated, truncated, info


def evaluate(model: Any, masked: bool, episodes: int) -> tuple[float, float, int]:
    """Deterministic success rate, mean return and insertions before contact over ``episodes`` seeded episodes.

    :param model: the trained model
    :param masked: whether to evaluate with the mask (passed to ``predict``)
    :param episodes: number of evaluation episodes
    """
    env = make_env(masked)
    inner: Any = env.env
    successes, returns = 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        done, total, info = False, 0.0, dict[str, Any]()
        while not done:
            masks = inner.action_masks() if masked else None
            action, _ = model.predict(obs, deterministic=True, action_masks=masks)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        successes += bool(info.get("is_success", False))
        returns.append(total)
    return successes / episodes, float(np.mean(returns)), inner.insertions_before_contact


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a tiny budget that only shows the route works")
    parser.add_argument("--algo", choices=("tsmpdqn", "hppo"), default="tsmpdqn")
    parser.add_argument("--primitives", type=int, default=10_000, help="training budget, in primitives (env steps)")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.quick:
        args.primitives, args.episodes = 200, 3
    th.set_num_threads(1)
    for masked in (False, True):
        env = make_env(masked)
        start = time.perf_counter()
        if args.algo == "tsmpdqn":
            kwargs: dict[str, Any] = {"learning_starts": 100} if args.quick else {}
            model: Any = TSMPDQN(
                "MlpPolicy", env, seed=args.seed, replay_buffer_kwargs={"handle_timeout_termination": False}, **kwargs
            )
        else:
            n_steps = 100 if args.quick else 1024
            model = HPPO(
                "MlpPolicy",
                env,
                seed=args.seed,
                n_steps=n_steps,
                batch_size=min(128, n_steps),
                gamma=0.95,
                ent_coef=0.01,
                handle_timeout_termination=False,
            )
        model.learn(args.primitives)
        tried = env.env.insertions_before_contact  # type: ignore[attr-defined]
        success, mean_return, eval_tried = evaluate(model, masked, args.episodes)
        label = "with the mask   " if masked else "without the mask"
        print(
            f"{args.algo} {label}: trained {args.primitives} primitives in {time.perf_counter() - start:.0f} s, "
            f"{tried} insertions before contact in training; deterministic success {success:.2f} "
            f"({args.episodes} episodes), mean return {mean_return:.1f}, {eval_tried} insertions before contact"
        )


if __name__ == "__main__":
    main()
