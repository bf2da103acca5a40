"""The real-robot env (id ``PegReal-v0``): the sim env's base and primitives on any Robot.

Typical use, with ``peg-robot-server`` running beside the arm::

    env = gymnasium.make("PegReal-v0", robot="192.168.1.20:47011", token=..., hole_position=(0.45, -0.1, 0.02))
    obs, info = env.reset(seed=0)
    action, _ = model.predict(obs)  # a policy trained on PegSquare-v0, unchanged
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from peg_envs.actions import PrimitiveActions
from peg_envs.checks import check_number
from peg_envs.controller import NON_FINITE, PrimitiveResult, non_finite_fields
from peg_envs.env_base import MAX_PRIMITIVES, PegEnvBase
from peg_envs.primitives import PrimitiveConfig
from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.task import EpisodeStart, HolePose, PegTask, StepOutcome


def configure_twin(env: PegRealEnv, start: EpisodeStart) -> None:
    """``reset_hook`` for a digital twin: place the twin's hole where the sim env would put its true hole."""
    env.robot.configure(hole_position=start.hole.position, hole_yaw=start.hole.yaw, noise_seed=start.noise_seed)


class PegRealEnv(PrimitiveActions, PegEnvBase):
    """## Description

    Peg insertion on a robot behind the :class:`~peg_envs.robots.base.Robot` interface (a physical arm, or the
    digital twin of :mod:`peg_envs.robots.twin`). Task, primitives, their exit conditions, the controller and the
    spaces are those of :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same code, :mod:`peg_envs.env_base`), so
    a policy trained in simulation runs here unchanged. What differs is the robot and what a real cell can know:
    the hole pose is only the configured **nominal** pose.

    ## Action Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Tuple(Discrete(3), Box(9))``, ``action_parameter_sizes`` =
    (4, 4, 1), or a ready-made :class:`~peg_envs.primitives.Primitive`.

    ## Observation Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Box(18)``, relative to the nominal hole.

    ## Rewards

    ``10 ** (3 - d)`` measures ``d`` (cm) to the goal under the *nominal* hole (the true one is unknown), so it is
    an estimate, not the sim's reward; on success it counts the primitives left, as in the sim
    (``success_reward_to_go``, see :class:`~peg_envs.task.PegTask`).

    ## Starting State

    Reset first stops the robot and, if the tip is below the start height, lifts it straight up along the hole
    axis (``retract``) so that it never drags the peg sideways out of the hole; then it calls ``reset_hook``, moves
    the tool to a start pose drawn from the seed exactly as the sim env draws it (same seed, same start pose), and
    tares the F/T sensor if the robot has ``tare()``. A non-finite reading after the move raises
    :class:`~peg_envs.robots.base.RobotFault`.

    ## Episode End

    **Success**: the tip is at least ``goal_depth - success_tolerance`` below the nominal top surface along the
    hole axis (the plate around the hole stops a peg that is not in it), or ``success_fn(state, nominal)`` if given
    (e.g. a switch at the hole's bottom). **Termination** on success, on a safety stop of the controller, or on a
    robot fault (the controller's ``"fault"`` exit: a protective stop, a
    :class:`~peg_envs.robots.safety.SafetyRobot` limit). A latched fault makes the next ``reset`` raise
    :class:`~peg_envs.robots.base.RobotFault` until the robot's ``reset_fault()`` is called: an operator decides. A
    lost connection raises :class:`~peg_envs.robots.remote.RobotConnectionError` from ``step`` or ``reset``.
    **Truncation** after ``max_primitives`` primitives.

    **Info**: ``is_success``, ``exit_reason``, ``primitive``, ``travel``, ``duration``, ``safety_stop``,
    ``detail``, ``n_primitives``, ``fault``, ``depth`` (m below the nominal top surface).

    ## Arguments

    :param robot: a Robot, or the address (``"host:port"`` or ``(host, port)``) of a ``peg-robot-server``
    :param token: the server's shared token, when ``robot`` is an address (default ``None``: none)
    :param timeout: seconds to wait for each reply of the server, when ``robot`` is an address (s; default 5)
    :param hole_position: nominal position of the hole's top-surface centre in the robot base frame (m; default
        the origin)
    :param hole_yaw: nominal yaw of the hole about the vertical (rad; default 0)
    :param max_primitives: primitives per episode before truncation (default 20)
    :param task: reset ranges, goal depth, success tolerance, workspace, safety limits; default ``None``: a
        default :class:`~peg_envs.task.PegTask`, the sim env's
    :param primitive_config: speeds and travel limits of the primitives; default ``None``: a default
        :class:`~peg_envs.primitives.PrimitiveConfig`, the sim env's
    :param safety_force: replaces ``task.safety_force``, the external force that stops any primitive and ends the
        episode (N; default ``None``: the task's, 30 N by default)
    :param safety_torque: replaces ``task.safety_torque`` (N m; default ``None``: the task's, 3 N m by default)
    :param success_fn: ``(state, nominal_hole) -> bool`` replacing the depth test (default ``None``)
    :param retract: lift the tip to the start height along the hole axis before the reset move (default ``True``)
    :param reset_hook: ``(env, EpisodeStart) -> None`` called in reset before the move to the start pose, with what
        the reset drew from its seed (:class:`~peg_envs.task.EpisodeStart`); :func:`configure_twin` for a digital
        twin (default ``None``)

    ## Version History

    * v0: the sim's primitives on any Robot, locally or through ``peg-robot-server``. Issue 15: built on the
      sim's base (:mod:`peg_envs.env_base`), ``step`` also takes a ready-made ``Primitive``.
    """

    metadata = {"render_modes": []}
    robot: Any  # any Robot; the optional methods (tare, configure, reset_fault) are duck-typed

    def __init__(
        self,
        robot: Robot | str | tuple[str, int],
        *,
        token: str | None = None,
        timeout: float = 5.0,
        hole_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        hole_yaw: float = 0.0,
        max_primitives: int = MAX_PRIMITIVES,
        task: PegTask | None = None,
        primitive_config: PrimitiveConfig | None = None,
        safety_force: float | None = None,
        safety_torque: float | None = None,
        success_fn: Callable[[ToolState, HolePose], bool] | None = None,
        retract: bool = True,
        reset_hook: Callable[[PegRealEnv, EpisodeStart], None] | None = None,
    ) -> None:
        # Checked before connecting (the base builds the robot last): a bad value must fail here, naming itself.
        check_number("timeout", timeout, low=0.0, low_open=True)
        task = task or PegTask()
        # the keywords replace the task's fields, so that the task stays the one place the limits are read from
        if safety_force is not None:
            task = dataclasses.replace(task, safety_force=safety_force)  # PegTask checks it
        if safety_torque is not None:
            task = dataclasses.replace(task, safety_torque=safety_torque)
        self._owns_robot = not isinstance(robot, Robot)
        super().__init__(lambda: _connect(robot, token, timeout), task=task,
                         primitive_config=primitive_config or PrimitiveConfig(), hole_position=hole_position,
                         hole_yaw=hole_yaw, max_primitives=max_primitives)
        self.success_fn = success_fn
        self.retract = retract
        self.reset_hook = reset_hook

    def depth(self, state: ToolState) -> float:
        """Depth of the tip below the nominal top surface along the (vertical) hole axis (m)."""
        return float(self.nominal_hole.position[2] - state.position[2])

    def is_success(self, state: ToolState) -> bool:
        if self.success_fn is not None:
            return bool(self.success_fn(state, self.nominal_hole))
        return self.depth(state) >= self.task.goal_depth - self.task.success_tolerance

    def close(self) -> None:
        """Stop the robot; close it if the env opened the connection itself."""
        try:
            self.robot.stop()
        except Exception:  # closing must not fail because the robot is already gone
            pass
        if self._owns_robot:
            self.robot.close()

    # --- the robot side of the base ----------------------------------------------------------------------------
    def _begin_episode(self, start: EpisodeStart) -> ToolState:
        state = self.robot.stop()
        if self.retract:
            top = self.nominal_hole.position[2] + self.task.start_height
            if state.position[2] < top:
                self.robot.move_to(np.array([state.position[0], state.position[1], top]), state.quaternion)
        if self.reset_hook is not None:
            self.reset_hook(self, start)
        self.robot.move_to(start.position, start.quaternion)
        tare = getattr(self.robot, "tare", None)
        if tare is not None:
            tare()
        state = self.robot.read_state()
        bad = non_finite_fields(state)
        if bad:  # an observation would turn the NaN into 0 and hide the broken sensor
            self.robot.stop()
            raise RobotFault(f"{NON_FINITE} at reset ({', '.join(bad)}): check the sensor and the driver")
        return state

    def _outcome(self, result: PrimitiveResult, steps_left: int) -> StepOutcome:
        # The true hole is unknown here: reward is measured against the nominal one, success by the cell's test.
        return self.task.outcome(result, self.nominal_hole, self.is_success, steps_left=steps_left)

    def _extra_info(self, outcome: StepOutcome, state: ToolState) -> dict[str, Any]:
        return {"fault": outcome.fault, "depth": self.depth(state)}


def _connect(robot: Robot | str | tuple[str, int], token: str | None, timeout: float) -> Robot:
    """``robot`` itself, or a :class:`~peg_envs.robots.remote.RemoteRobot` connected to its address."""
    if isinstance(robot, Robot):
        return robot
    from peg_envs.robots.remote import RemoteRobot

    return RemoteRobot(robot, token=token, timeout=timeout)
