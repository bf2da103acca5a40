"""The base of every peg env: task, controller, spaces, the reset skeleton and the step bookkeeping.

The envs differ in two things only, and their subclasses supply just those:

* the **robot** and what the cell knows about the hole: the simulation (:class:`~peg_envs.peg_in_hole.PegSimEnv`:
  a MuJoCo robot, the true hole pose, rendering) or a real cell (:class:`~peg_envs.real.PegRealEnv`: any
  :class:`~peg_envs.robots.base.Robot`, the nominal hole only);
* the **action interface** (:mod:`peg_envs.actions`): the paper's hybrid primitives, or velocity control.

Everything else is here, once: the task (:class:`~peg_envs.task.PegTask`: reset draw, observation, reward,
success, workspace and safety limits) and the primitive constants (:class:`~peg_envs.primitives.PrimitiveConfig`)
are passed in as objects, whose fields hold every default; the controller is built from them; ``reset`` draws
the episode from the seed in the one order every env uses; ``step`` counts steps, truncates after
:attr:`PegEnvBase.max_steps` and builds reward, termination and ``info``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from peg_envs.config import EpisodeConfig, PrimitiveConfig
from peg_envs.controller import PrimitiveController, PrimitiveResult
from peg_envs.robots.base import Robot, ToolState
from peg_envs.task import EpisodeStart, HolePose, PegTask, StepOutcome

#: default primitives per episode before truncation (the paper's H is 10 or 20)
MAX_PRIMITIVES = EpisodeConfig.max_primitives


class PegEnvBase(gym.Env):
    """Peg insertion through a :class:`~peg_envs.controller.PrimitiveController`; see the module docstring.

    Subclasses implement :meth:`_begin_episode`, :meth:`_outcome` and :meth:`_extra_info` (the robot side)
    and mix in an action interface of :mod:`peg_envs.actions` (:meth:`_make_action_space`, :meth:`_act`,
    :attr:`action_parameter_sizes`).

    :param make_robot: builds the robot; called after the arguments are checked, so that a bad argument fails
        before a connection is opened or a model compiled
    :param task: the task constants (:class:`~peg_envs.task.PegTask`)
    :param primitive_config: the primitive constants (:class:`~peg_envs.primitives.PrimitiveConfig`)
    :param episode: the nominal hole pose and the primitives per episode before truncation (steps, unless a
        subclass sets :attr:`max_steps` otherwise)
    """

    #: Box entries owned by each discrete action, in order (the hybrid layout sb3_hybrid reads); ``None``: the
    #: action is not hybrid. Set by the action interface.
    action_parameter_sizes: tuple[int, ...] | None
    observation_space: spaces.Box
    robot: Robot

    def __init__(
        self,
        make_robot: Callable[[], Robot],
        *,
        task: PegTask,
        primitive_config: PrimitiveConfig,
        episode: EpisodeConfig,
    ) -> None:
        self.nominal_hole = HolePose(np.asarray(episode.hole_position, dtype=np.float64), float(episode.hole_yaw))
        self.max_primitives = episode.max_primitives
        #: steps before truncation
        self.max_steps = episode.max_primitives
        self.task = task
        self.primitive_config = primitive_config
        self.robot = make_robot()
        self.controller = PrimitiveController(self.robot, task.workspace(self.nominal_hole), task.safety_force,
                                              task.safety_torque)
        self.observation_space = task.observation_space()
        self.action_space = self._make_action_space()
        self._n_primitives = 0
        self._needs_reset = True

    # --- Gymnasium API -----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # Every env draws from this one function: one seed, one episode, in the sim and on a real cell alike.
        state = self._begin_episode(self.task.sample_episode(self.np_random, self.nominal_hole))
        self._n_primitives = 0
        self._needs_reset = False
        return self.task.observation(state, self.nominal_hole), self._info(StepOutcome(), None, "none", state)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(): the episode has ended")
        result, name = self._act(action)
        self._n_primitives += 1
        outcome = self._outcome(result, steps_left=self.max_steps - self._n_primitives)
        truncated = not outcome.terminated and self._n_primitives >= self.max_steps
        self._needs_reset = outcome.terminated or truncated
        info = self._info(outcome, result, name, result.state)
        return self.task.observation(result.state, self.nominal_hole), outcome.reward, outcome.terminated, truncated, info

    # --- what the subclasses supply ------------------------------------------------------------------------------
    def _make_action_space(self) -> gym.Space:
        """The action space (the action interface's)."""
        raise NotImplementedError

    def _act(self, action: Any) -> tuple[PrimitiveResult, str]:
        """Run ``action`` on the controller (the action interface's); the result and the name for ``info["primitive"]``."""
        raise NotImplementedError

    def _begin_episode(self, start: EpisodeStart) -> ToolState:
        """Bring the robot to the start drawn from the seed; the state the first observation is taken from."""
        raise NotImplementedError

    def _outcome(self, result: PrimitiveResult, steps_left: int) -> StepOutcome:
        """Success, reward and the reasons to end the episode after ``result``, measured as the cell can."""
        raise NotImplementedError

    def _extra_info(self, outcome: StepOutcome, state: ToolState) -> dict[str, Any]:
        """The subclass's ``info`` entries besides the shared ones of :meth:`~peg_envs.task.StepOutcome.info`."""
        return {}

    def _info(self, outcome: StepOutcome, result: PrimitiveResult | None, primitive: str, state: ToolState) -> dict[str, Any]:
        return {**outcome.info(result, primitive, self._n_primitives), **self._extra_info(outcome, state)}
