"""Your own hybrid-action env: a tiny one written here, trained with TS-MP-DQN from Python.

A point on a plane must reach an observed goal and then say "finish". Each action is a discrete choice plus
continuous parameters, which is what sb3-hybrid's algorithms take:

==  ======  ==========================================  ====================
k   action  parameters (its slice of x)                 bounds
==  ======  ==========================================  ====================
0   move    x[0:2]: displacement (dx, dy) / 0.5          [-1, 1]^2
1   slide   x[2]: displacement along x / 1.0             [-1, 1]
2   finish  none                                        (ends the episode)
==  ======  ==========================================  ====================

The action space is ``Tuple(Discrete(3), Box(-1, 1, (3,)))``: the Box holds the parameters of all three actions,
concatenated. The class attribute ``action_parameter_sizes = (2, 1, 0)`` declares which slice is whose; without it
sb3-hybrid would infer an equal split, (1, 1, 1), which is wrong here. Reward: 1 for finishing within 0.2 of the
goal, else 0; episodes end on finish or after 10 steps.

Importing this module registers ``HybridPoint-v0`` (``examples/custom_env_zoo.py`` trains it through RL Zoo with
``--gym-packages custom_env``).

Usage::

    python examples/custom_env.py            # 5,000 steps, then 100 evaluation episodes (seed 0: all 100 succeeded)
    python examples/custom_env.py --quick    # 300 steps, 10 episodes: only shows the route works (seconds)
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ENV_ID = "HybridPoint-v0"


class HybridPointEnv(gym.Env):
    """Reach an observed goal on the plane, then finish (see the module docstring).

    :param max_steps: steps before truncation
    :param move_size: largest displacement of "move" along each axis
    :param slide_size: largest displacement of "slide" along x
    :param tolerance: distance to the goal within which "finish" pays 1
    """

    metadata: dict[str, Any] = {"render_modes": []}
    #: parameters owned by each discrete action: move x[0:2], slide x[2:3], finish none
    action_parameter_sizes = (2, 1, 0)

    def __init__(self, max_steps: int = 10, move_size: float = 0.5, slide_size: float = 1.0,
                 tolerance: float = 0.2, render_mode: str | None = None) -> None:
        self.max_steps, self.move_size, self.slide_size, self.tolerance = max_steps, move_size, slide_size, tolerance
        self.render_mode = render_mode
        # observation: the point (x, y) and the goal (x, y)
        self.observation_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.action_space = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)))
        self._point = np.zeros(2)
        self._goal = np.zeros(2)
        self._steps = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._point, self._goal]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._point = self.np_random.uniform(-1.0, 1.0, 2)
        self._goal = self.np_random.uniform(-1.0, 1.0, 2)
        self._steps = 0
        return self._obs(), {}

    def step(self, action):
        k, x = action
        k = int(k)
        x = np.clip(np.asarray(x, dtype=np.float64), -1.0, 1.0)
        self._steps += 1
        reward, terminated = 0.0, False
        if k == 0:
            self._point = np.clip(self._point + self.move_size * x[0:2], -1.0, 1.0)
        elif k == 1:
            self._point[0] = np.clip(self._point[0] + self.slide_size * x[2], -1.0, 1.0)
        else:
            terminated = True
            success = bool(np.linalg.norm(self._point - self._goal) <= self.tolerance)
            reward = float(success)
        truncated = not terminated and self._steps >= self.max_steps
        info = {"is_success": terminated and reward > 0}
        return self._obs(), reward, terminated, truncated, info


gym.register(ENV_ID, entry_point=HybridPointEnv)


def main() -> None:
    import torch as th
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from sb3_hybrid import TSMPDQN

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a tiny budget that only shows the route works")
    parser.add_argument("--steps", type=int, default=5_000, help="training budget (env steps)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    steps, episodes = (300, 10) if args.quick else (args.steps, 100)
    th.set_num_threads(1)

    # Gymnasium's own checker accepts Tuple action spaces (SB3's check_env does not)
    check_env(gym.make(ENV_ID).unwrapped)
    # the layout is read from the env's action_parameter_sizes; TSMPDQN(..., action_parameter_sizes=(2, 1, 0))
    # declares it for an env that has no such attribute. A short episode needs no long-horizon discount.
    model = TSMPDQN("MlpPolicy", gym.make(ENV_ID), seed=args.seed, learning_starts=100, gamma=0.9,
                    policy_kwargs={"net_arch": {"pi": [64, 64], "qf": [64, 64]}})
    model.learn(steps, progress_bar=True)

    env = Monitor(gym.make(ENV_ID))
    env.reset(seed=1000)  # seeds the evaluation episodes
    mean_return, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=True)
    print(f"{ENV_ID} after {steps} steps: success rate {mean_return:.2f} over {episodes} episodes "
          f"(uniformly random actions: about 0.03)")
    # one (k, x) for one observation; x holds all three actions' parameters, the env reads the slice of k
    obs, _ = env.reset(seed=0)
    (k, x), _ = model.predict(obs, deterministic=True)
    print(f"first action from {np.round(obs, 2)}: k={int(k)} x={np.round(x, 2)}")


if __name__ == "__main__":
    main()
