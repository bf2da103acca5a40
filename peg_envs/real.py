"""The real-robot env: the sim env's primitives, controller, observation and action spaces, on any Robot.

Typical use, with ``peg-robot-server`` running beside the arm::

    env = gymnasium.make("PegReal-v0", robot="192.168.1.20:47011", token=..., hole_position=(0.45, -0.1, 0.02))
    obs, info = env.reset(seed=0)
    action, _ = model.predict(obs)  # a policy trained on PegSquare-v0, unchanged
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from peg_envs.controller import NON_FINITE, PrimitiveController, PrimitiveResult, non_finite_fields
from peg_envs.primitives import (
    ACTION_PARAMETER_SIZES,
    PrimitiveConfig,
    PrimitiveType,
    hybrid_action_space,
    make_primitive,
    validate_action,
)
from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.task import EpisodeStart, HolePose, PegTask, StepOutcome, check_number, check_vector

#: what :meth:`PegRealEnv.reset` drew from its seed (the name ``reset_hook`` callbacks know it by)
ResetSample = EpisodeStart


def configure_twin(env: PegRealEnv, sample: ResetSample) -> None:
    """``reset_hook`` for a digital twin: place the twin's hole where the sim env would put its true hole."""
    env.robot.configure(hole_position=sample.hole.position, hole_yaw=sample.hole.yaw, noise_seed=sample.noise_seed)


class PegRealEnv(gym.Env):
    """Peg insertion on a robot behind the :class:`~peg_envs.robots.base.Robot` interface (a physical arm).

    Observation and action spaces, primitives, their exit conditions and the controller are those of
    :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same code), so a policy trained in simulation runs here
    unchanged. What differs is what a real cell can know:

    * The hole pose is only the configured **nominal** pose; the observation is relative to it, as in the sim.
    * **Reward** ``10 ** (3 - d)`` measures ``d`` (cm) to the goal under the *nominal* hole (the true one is
      unknown), so it is an estimate, not the sim's reward; on success it counts the primitives left, as in
      the sim (``PegTask.success_reward_to_go``).
    * **Success**: the tip is at least ``goal_depth - success_tolerance`` below the nominal top surface along
      the hole axis (the plate around the hole stops a peg that is not in it), or ``success_fn(state, nominal)``
      if given (e.g. a switch at the hole's bottom).
    * **Reset** first stops the robot and, if the tip is below the start height, lifts it straight up along
      the hole axis (``retract``) so that it never drags the peg sideways out of the hole; then it moves the
      tool to a start pose drawn from the seed exactly as the sim env draws it (same seed, same start pose),
      and tares the F/T sensor if the robot has ``tare()``.
    * **Termination** on success, on a safety stop of the controller, or on a robot fault (the controller's
      ``"fault"`` exit: a protective stop, a :class:`~peg_envs.robots.safety.SafetyRobot` limit). A latched
      fault makes the next ``reset`` raise :class:`~peg_envs.robots.base.RobotFault` until the robot's
      ``reset_fault()`` is called: an operator decides. A lost connection raises
      :class:`~peg_envs.robots.remote.RobotConnectionError` from ``step`` or ``reset``.

    **Info**: ``is_success``, ``exit_reason``, ``primitive``, ``travel``, ``duration``, ``safety_stop``,
    ``fault``, ``detail``, ``n_primitives``, ``depth`` (m below the nominal top surface).

    :param robot: a Robot, or the address (``"host:port"`` or ``(host, port)``) of a ``peg-robot-server``
    :param token: the server's shared token, when ``robot`` is an address
    :param timeout: seconds to wait for each reply of the server, when ``robot`` is an address
    :param hole_position: nominal position of the hole's top-surface centre in the robot base frame (m)
    :param hole_yaw: nominal yaw of the hole about the vertical (rad)
    :param max_primitives: primitives per episode before truncation
    :param task: reset ranges, goal depth, success tolerance, workspace; default: the sim env's
    :param primitive_config: speeds and travel limits of the primitives; default: the sim env's
    :param safety_force: external force that stops any primitive and ends the episode (N)
    :param safety_torque: external torque that stops any primitive and ends the episode (N m)
    :param success_fn: ``(state, nominal_hole) -> bool`` replacing the depth test
    :param retract: lift the tip to the start height along the hole axis before the reset move
    :param reset_hook: ``(env, ResetSample) -> None`` called in reset before the move to the start pose;
        :func:`configure_twin` for a digital twin
    """

    metadata = {"render_modes": []}
    #: Box entries owned by each discrete action, in order (the hybrid layout sb3_hybrid reads)
    action_parameter_sizes: tuple[int, ...] = ACTION_PARAMETER_SIZES

    def __init__(
        self,
        robot: Robot | str | tuple[str, int],
        *,
        token: str | None = None,
        timeout: float = 5.0,
        hole_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        hole_yaw: float = 0.0,
        max_primitives: int = 20,
        task: PegTask | None = None,
        primitive_config: PrimitiveConfig | None = None,
        safety_force: float = 30.0,
        safety_torque: float = 3.0,
        success_fn: Callable[[ToolState, HolePose], bool] | None = None,
        retract: bool = True,
        reset_hook: Callable[[PegRealEnv, ResetSample], None] | None = None,
    ) -> None:
        if max_primitives < 1:
            raise ValueError(f"max_primitives must be at least 1, got {max_primitives}")
        # Checked before connecting: a NaN hole pose or a negative force limit must fail here, naming itself.
        check_vector("hole_position", hole_position, 3)
        check_number("hole_yaw", hole_yaw)
        for name, value in (("timeout", timeout), ("safety_force", safety_force), ("safety_torque", safety_torque)):
            check_number(name, value, low=0.0, low_open=True)
        self._owns_robot = not isinstance(robot, Robot)
        if isinstance(robot, Robot):
            self.robot: Any = robot
        else:
            from peg_envs.robots.remote import RemoteRobot

            self.robot = RemoteRobot(robot, token=token, timeout=timeout)
        self.nominal_hole = HolePose(np.asarray(hole_position, dtype=np.float64), float(hole_yaw))
        self.max_primitives = max_primitives
        self.task = task or PegTask()
        self.primitive_config = primitive_config or PrimitiveConfig()
        self.controller = PrimitiveController(self.robot, self.task.workspace(self.nominal_hole), safety_force, safety_torque)
        self.success_fn = success_fn
        self.retract = retract
        self.reset_hook = reset_hook
        self.observation_space = self.task.observation_space()
        self.action_space = hybrid_action_space()
        self._n_primitives = 0
        self._needs_reset = True

    def depth(self, state: ToolState) -> float:
        """Depth of the tip below the nominal top surface along the (vertical) hole axis (m)."""
        return float(self.nominal_hole.position[2] - state.position[2])

    def is_success(self, state: ToolState) -> bool:
        if self.success_fn is not None:
            return bool(self.success_fn(state, self.nominal_hole))
        return self.depth(state) >= self.task.goal_depth - self.task.success_tolerance

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # The sim env draws from the same function: one seed, one start pose in both.
        sample = self.task.sample_episode(self.np_random, self.nominal_hole)
        state = self.robot.stop()
        if self.retract:
            top = self.nominal_hole.position[2] + self.task.start_height
            if state.position[2] < top:
                self.robot.move_to(np.array([state.position[0], state.position[1], top]), state.quaternion)
        if self.reset_hook is not None:
            self.reset_hook(self, sample)
        self.robot.move_to(sample.position, sample.quaternion)
        tare = getattr(self.robot, "tare", None)
        if tare is not None:
            tare()
        state = self.robot.read_state()
        bad = non_finite_fields(state)
        if bad:  # an observation would turn the NaN into 0 and hide the broken sensor
            self.robot.stop()
            raise RobotFault(f"{NON_FINITE} at reset ({', '.join(bad)}): check the sensor and the driver")
        self._n_primitives = 0
        self._needs_reset = False
        info = self._info(StepOutcome(), None, "none", state)
        return self.task.observation(state, self.nominal_hole), info

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(): the episode has ended")
        k, params = validate_action(action)
        result = self.controller.run(make_primitive(k, params, self.primitive_config))
        self._n_primitives += 1
        # The true hole is unknown here: reward is measured against the nominal one, success by the cell's test.
        outcome = self.task.outcome(
            result, self.nominal_hole, self.is_success, steps_left=self.max_primitives - self._n_primitives
        )
        truncated = not outcome.terminated and self._n_primitives >= self.max_primitives
        self._needs_reset = outcome.terminated or truncated
        info = self._info(outcome, result, PrimitiveType(k).name.lower(), result.state)
        return self.task.observation(result.state, self.nominal_hole), outcome.reward, outcome.terminated, truncated, info

    def _info(self, outcome: StepOutcome, result: PrimitiveResult | None, primitive: str, state: ToolState) -> dict[str, Any]:
        return {**outcome.info(result, primitive, self._n_primitives), "fault": outcome.fault, "depth": self.depth(state)}

    def close(self) -> None:
        """Stop the robot; close it if the env opened the connection itself."""
        try:
            self.robot.stop()
        except Exception:  # closing must not fail because the robot is already gone
            pass
        if self._owns_robot:
            self.robot.close()

