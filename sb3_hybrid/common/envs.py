"""Tiny hybrid-action environments with a known optimal return, for tests and quick checks.

Most take ``(k, x)`` actions from ``Tuple((Discrete(K), Box(-1, 1, (P,))))`` and declare their parameter
layout through ``action_parameter_sizes``; :class:`HybridFormBanditEnv` writes its action space in any of the
three forms of :mod:`sb3_hybrid.common.spaces` (flat, nested, per-action Boxes), with different bounds per action.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hybrid.common.spaces import FLAT, NESTED, PER_ACTION, check_hybrid_action, hybrid_action_form, hybrid_action_layout


class HybridBanditEnv(gym.Env):
    """One-step contextual bandit: pick the right discrete action AND the right parameters.

    ====================  ==============================================================================
    Observation           ``[one-hot(c) (3), t]``: the rewarding action c and a target t in [-1, 1]
    Action                ``Tuple(Discrete(3), Box(-1, 1, (3,)))``, layout ``(1, 2, 0)``
    Reward                k != c: 0. k == c: action 0 gives ``1 - |x_0 - t|``, action 1
                          ``1 - (|x_1 - t| + |x_2 + t|) / 2``, action 2 (no parameters) gives 1
    Termination           after the single step
    Optimal return        1.0 (a uniformly random policy averages 0.19)
    ====================  ==============================================================================

    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_parameter_sizes = (1, 2, 0)
    optimal_return = 1.0

    def __init__(self, render_mode: str | None = None):
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.action_space = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)))
        self._layout = hybrid_action_layout(self.action_space, self.action_parameter_sizes)
        self._choice, self._target = 0, 0.0

    def _observation(self) -> np.ndarray:
        obs = np.zeros(4, dtype=np.float32)
        obs[self._choice] = 1.0
        obs[3] = self._target
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._choice = int(self.np_random.integers(3))
        self._target = float(self.np_random.uniform(-1.0, 1.0))
        return self._observation(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        k, x = check_hybrid_action(action, self._layout)
        t = self._target
        if k != self._choice:
            reward = 0.0
        elif k == 0:
            reward = 1.0 - abs(float(x[0]) - t)
        elif k == 1:
            reward = 1.0 - (abs(float(x[1]) - t) + abs(float(x[2]) + t)) / 2.0
        else:
            reward = 1.0
        return self._observation(), reward, True, False, {"is_success": reward > 0.9}


class HybridReachEnv(gym.Env):
    """Multi-step reach task where only bootstrapping connects the moves to the final reward.

    A point starts at p uniform in [-1, 1] and must be moved to within ``tolerance`` of the goal (0 by
    default), then the agent must choose "finish". Moves earn nothing; the reward comes only from the final
    step. The goal is not observed: ``HybridReachEnv(goal=0.5)`` is a related task with the same spaces and
    a shifted goal, the toy counterpart of a different peg hole for transfer-learning tests.

    ====================  ==============================================================================
    Observation           ``[p]`` (or ``{"position": [p], "steps_left": [n / max_steps]}`` with
                          ``dict_observation=True``)
    Action                ``Tuple(Discrete(2), Box(-1, 1, (1,)))``, layout ``(1, 0)``:
                          0 = move by ``step_size * x_0``; 1 = finish (no parameters)
    Reward                finish within tolerance of the goal: 1; otherwise 0
    Termination           on finish; truncation after ``max_steps`` steps
    Optimal return        1.0 from every start with ``|goal| <= 1`` (at most four moves of 0.5 then
                          finish; two for the default goal); a uniformly random policy averages 0.14
    ====================  ==============================================================================

    :param max_steps: steps before truncation
    :param step_size: largest move per step
    :param tolerance: distance to the goal at which "finish" pays
    :param dict_observation: give a Dict observation (for ``MultiInputPolicy`` tests)
    :param goal: the position "finish" must be near (unobserved); in [-1, 1] to keep the optimal return 1
    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_parameter_sizes = (1, 0)
    optimal_return = 1.0

    def __init__(
        self,
        max_steps: int = 8,
        step_size: float = 0.5,
        tolerance: float = 0.15,
        dict_observation: bool = False,
        render_mode: str | None = None,
        goal: float = 0.0,
    ):
        if not -1.0 <= goal <= 1.0:
            raise ValueError(f"goal must lie in [-1, 1] (the starts' range), got {goal}")
        self.max_steps = max_steps
        self.step_size = step_size
        self.tolerance = tolerance
        self.dict_observation = dict_observation
        self.goal = float(goal)
        self.render_mode = render_mode
        position_space = spaces.Box(-2.0, 2.0, (1,), dtype=np.float32)
        if dict_observation:
            self.observation_space: spaces.Space = spaces.Dict(
                {"position": position_space, "steps_left": spaces.Box(0.0, 1.0, (1,), dtype=np.float32)}
            )
        else:
            self.observation_space = position_space
        self.action_space = spaces.Tuple((spaces.Discrete(2), spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)))
        self._layout = hybrid_action_layout(self.action_space, self.action_parameter_sizes)
        self._position, self._steps = 0.0, 0

    def _observation(self) -> np.ndarray | dict[str, np.ndarray]:
        position = np.array([self._position], dtype=np.float32)
        if not self.dict_observation:
            return position
        steps_left = np.array([(self.max_steps - self._steps) / self.max_steps], dtype=np.float32)
        return {"position": position, "steps_left": steps_left}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._position = float(self.np_random.uniform(-1.0, 1.0))
        self._steps = 0
        return self._observation(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        k, x = check_hybrid_action(action, self._layout)
        self._steps += 1
        reward, terminated = 0.0, False
        if k == 0:
            self._position = float(np.clip(self._position + self.step_size * float(x[0]), -2.0, 2.0))
        else:
            terminated = True
            reward = 1.0 if abs(self._position - self.goal) < self.tolerance else 0.0
        truncated = not terminated and self._steps >= self.max_steps
        return self._observation(), reward, terminated, truncated, {"is_success": reward > 0}


class HybridGoalReachEnv(gym.Env):
    """Goal-conditioned reach (for HER): move a point to a random goal; Dict observation with goals.

    ====================  ==============================================================================
    Observation           ``{"observation": [p], "achieved_goal": [p], "desired_goal": [g]}``
    Action                ``Tuple(Discrete(2), Box(-1, 1, (1,)))``, layout ``(1, 0)``:
                          0 = move by ``step_size * x_0``; 1 = stay (no parameters)
    Reward                0 when ``|p - g| < tolerance``, else -1 (``compute_reward`` for relabelling)
    Termination           when the goal is reached; truncation after ``max_steps``
    ====================  ==============================================================================

    :param max_steps: steps before truncation
    :param step_size: largest move per step
    :param tolerance: distance at which the goal counts as reached
    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_parameter_sizes = (1, 0)

    def __init__(self, max_steps: int = 8, step_size: float = 0.5, tolerance: float = 0.15, render_mode: str | None = None):
        self.max_steps = max_steps
        self.step_size = step_size
        self.tolerance = tolerance
        self.render_mode = render_mode
        box = spaces.Box(-2.0, 2.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Tuple((spaces.Discrete(2), spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)))
        self._layout = hybrid_action_layout(self.action_space, self.action_parameter_sizes)
        self._position, self._goal, self._steps = 0.0, 0.0, 0

    def _observation(self) -> dict[str, np.ndarray]:
        position = np.array([self._position], dtype=np.float32)
        return {"observation": position, "achieved_goal": position.copy(), "desired_goal": np.array([self._goal], np.float32)}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.abs(np.asarray(achieved_goal) - np.asarray(desired_goal)).sum(axis=-1)
        return -(distance >= self.tolerance).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._position = float(self.np_random.uniform(-1.0, 1.0))
        self._goal = float(self.np_random.uniform(-1.0, 1.0))
        self._steps = 0
        return self._observation(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        k, x = check_hybrid_action(action, self._layout)
        self._steps += 1
        if k == 0:
            self._position = float(np.clip(self._position + self.step_size * float(x[0]), -2.0, 2.0))
        obs = self._observation()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None))
        terminated = reward == 0.0
        truncated = not terminated and self._steps >= self.max_steps
        return obs, reward, terminated, truncated, {"is_success": terminated}


class HybridFormBanditEnv(gym.Env):
    """:class:`HybridBanditEnv` with its action space written in any of the three forms, each action's
    parameters in bounds of their own, and optionally a ``Tuple`` observation.

    In the scaled space ``[-1, 1]`` the task is exactly HybridBanditEnv's, so the same budgets apply; an
    algorithm that ignores an action's own bounds (e.g. treats every parameter as lying in ``[-1, 1]``)
    cannot reach the targets ``1 + t`` and ``10 - 10 t``.

    ====================  ==============================================================================
    Observation           ``[one-hot(c) (3), t]`` (Box), or with ``tuple_observation=True``
                          ``(array([t]), c)`` from ``Tuple(Box(-1, 1, (1,)), Discrete(3))``
    Action                0 "jump": one parameter in [0, 2] (float32); 1 "run": two parameters in
                          [-1, 1] x [0, 20] (float64 in the per-action forms); 2 "stop": none.
                          ``"flat"``: ``Tuple(Discrete(3), Box([0, -1, 0], [2, 1, 20]))``, layout (1, 2, 0);
                          ``"nested"``: ``Tuple(Discrete(3), Tuple(Box_0, Box_1, Box(shape (0,))))``;
                          ``"per_action"``: ``Tuple(Discrete(3), Box_0, Box_1)`` (stop's Box left out)
    Reward                k != c: 0. k == c: jump gives ``1 - |x - (1 + t)|``, run
                          ``1 - (|x_1 - t| + |x_2 - (10 - 10 t)| / 10) / 2``, stop gives 1
    Termination           after the single step
    Optimal return        1.0 (a uniformly random policy averages about 0.19, as HybridBanditEnv)
    ====================  ==============================================================================

    :param action_form: ``"flat"``, ``"nested"`` or ``"per_action"``
    :param tuple_observation: give the observation as a ``Tuple(Box, Discrete)`` (for the README's recipe:
        ``gymnasium.wrappers.FlattenObservation``)
    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_parameter_sizes = (1, 2, 0)
    optimal_return = 1.0

    def __init__(self, action_form: str = NESTED, tuple_observation: bool = False, render_mode: str | None = None):
        self.render_mode = render_mode
        self.tuple_observation = tuple_observation
        if tuple_observation:
            self.observation_space: spaces.Space = spaces.Tuple(
                (spaces.Box(-1.0, 1.0, (1,), dtype=np.float32), spaces.Discrete(3))
            )
        else:
            self.observation_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        jump = spaces.Box(0.0, 2.0, (1,), dtype=np.float32)
        run = spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, 20.0]), dtype=np.float64)
        stop = spaces.Box(-1.0, 1.0, (0,), dtype=np.float32)
        if action_form == FLAT:
            box = spaces.Box(np.array([0.0, -1.0, 0.0], np.float32), np.array([2.0, 1.0, 20.0], np.float32), dtype=np.float32)
            self.action_space: spaces.Tuple = spaces.Tuple((spaces.Discrete(3), box))
        elif action_form == NESTED:
            self.action_space = spaces.Tuple((spaces.Discrete(3), spaces.Tuple((jump, run, stop))))
        elif action_form == PER_ACTION:
            self.action_space = spaces.Tuple((spaces.Discrete(3), jump, run))
        else:
            raise ValueError(f"action_form must be one of {(FLAT, NESTED, PER_ACTION)}, got {action_form!r}")
        self.action_form = action_form
        # Parses and validates every action in the env's own form (what a user's env would do by hand).
        self._form = hybrid_action_form(self.action_space, self.action_parameter_sizes)
        self._choice, self._target = 0, 0.0

    def _observation(self) -> Any:
        if self.tuple_observation:
            return np.array([self._target], dtype=np.float32), self._choice
        obs = np.zeros(4, dtype=np.float32)
        obs[self._choice] = 1.0
        obs[3] = self._target
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._choice = int(self.np_random.integers(3))
        self._target = float(self.np_random.uniform(-1.0, 1.0))
        return self._observation(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        k, x = self._form.to_flat(action)
        t = self._target
        if k != self._choice:
            reward = 0.0
        elif k == 0:
            reward = 1.0 - abs(float(x[0]) - (1.0 + t))
        elif k == 1:
            reward = 1.0 - (abs(float(x[1]) - t) + abs(float(x[2]) - (10.0 - 10.0 * t)) / 10.0) / 2.0
        else:
            reward = 1.0
        return self._observation(), reward, True, False, {"is_success": reward > 0.9}


class HybridMultiDiscreteBanditEnv(gym.Env):
    """One-step bandit with a ``Tuple((MultiDiscrete([2, 3]), Box(-1, 1, (2,))))`` action: two discrete choices and
    two continuous parameters shared by them.

    ====================  ==============================================================================
    Observation           ``[one-hot(c_0) (2), one-hot(c_1) (3), t]``: the rewarding choices and a target t
    Action                ``(array([k_0, k_1]), x)`` with ``x`` in ``[-1, 1]^2``
    Reward                ``0.25 [k_0 == c_0] + 0.25 [k_1 == c_1] + 0.5 (1 - (|x_0 - t| + |x_1 + t|) / 4)``
    Termination           after the single step
    Optimal return        1.0 (a uniformly random policy averages about 0.55)
    ====================  ==============================================================================

    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    optimal_return = 1.0

    def __init__(self, render_mode: str | None = None):
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-1.0, 1.0, (6,), dtype=np.float32)
        self.action_space = spaces.Tuple((spaces.MultiDiscrete([2, 3]), spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)))
        self._choices, self._target = (0, 0), 0.0

    def _observation(self) -> np.ndarray:
        obs = np.zeros(6, dtype=np.float32)
        obs[self._choices[0]] = 1.0
        obs[2 + self._choices[1]] = 1.0
        obs[5] = self._target
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._choices = (int(self.np_random.integers(2)), int(self.np_random.integers(3)))
        self._target = float(self.np_random.uniform(-1.0, 1.0))
        return self._observation(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        discrete, x = action
        discrete = np.asarray(discrete).reshape(-1)
        x = np.asarray(x, dtype=np.float32).reshape(-1)
        if discrete.shape != (2,) or x.shape != (2,) or not self.action_space.contains((discrete.astype(np.int64), x)):
            raise ValueError(f"Invalid action {action!r} for {self.action_space}")
        t = self._target
        reward = 0.25 * float(discrete[0] == self._choices[0]) + 0.25 * float(discrete[1] == self._choices[1])
        reward += 0.5 * (1.0 - (abs(float(x[0]) - t) + abs(float(x[1]) + t)) / 4.0)
        return self._observation(), reward, True, False, {"is_success": reward > 0.95}


class MaskedActionError(RuntimeError):
    """A masked (invalid) discrete action was executed."""


class HybridMaskedBanditEnv(gym.Env):
    """:class:`HybridBanditEnv` with invalid-action masks: in each episode one of the two wrong discrete actions is
    masked, and executing a masked action raises :class:`MaskedActionError` (so a test fails if one is ever executed).

    ====================  ==============================================================================
    Observation           ``[one-hot(c) (3), t, mask (3)]``: the rewarding action, the target, the mask
    Action                ``Tuple(Discrete(3), Box(-1, 1, (3,)))``, layout ``(1, 2, 0)``
    ``action_masks()``    ``mask``: True for c and for one of the two other actions
    Reward                as HybridBanditEnv
    Termination           after the single step
    Optimal return        1.0 (over the valid actions)
    ====================  ==============================================================================

    :param render_mode: unused, for the Gymnasium API
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_parameter_sizes = (1, 2, 0)
    optimal_return = 1.0

    def __init__(self, render_mode: str | None = None):
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-1.0, 1.0, (7,), dtype=np.float32)
        self.action_space = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)))
        self._bandit = HybridBanditEnv()
        self._mask = np.ones(3, dtype=bool)

    def action_masks(self) -> np.ndarray:
        """The valid discrete actions of the current state."""
        return self._mask.copy()

    def _observation(self, bandit_obs: np.ndarray) -> np.ndarray:
        return np.concatenate([bandit_obs, self._mask.astype(np.float32)])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self._bandit.reset(seed=int(self.np_random.integers(2**31)))
        others = [k for k in range(3) if k != self._bandit._choice]
        self._mask = np.ones(3, dtype=bool)
        self._mask[others[int(self.np_random.integers(2))]] = False
        return self._observation(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        k = int(action[0])
        if not self._mask[k]:
            raise MaskedActionError(f"masked action {k} executed (mask {self._mask})")
        obs, reward, terminated, truncated, info = self._bandit.step(action)
        return self._observation(obs), reward, terminated, truncated, {**info, "action_mask": self._mask.copy()}
