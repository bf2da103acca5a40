"""The real-robot env (id ``PegReal-v0``): the sim env's base and primitives on any Robot.

Typical use, with ``peg-robot-server`` running beside the arm::

    env = gymnasium.make("PegReal-v0", robot="192.168.1.20:47011", token=..., hole_position=(0.45, -0.1, 0.02))
    obs, info = env.reset(seed=0)
    action, _ = model.predict(obs)  # a policy trained on PegSquare-v0, unchanged
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from peg_envs.actions import PrimitiveActions, VelocityActions
from peg_envs.config import (
    REAL_SETTINGS,
    EpisodeConfig,
    PrimitiveConfig,
    RealConfig,
    VelocityConfig,
    document_settings,
    read_settings,
    settings_of,
)
from peg_envs.controller import PrimitiveResult
from peg_envs.env_base import PegEnvBase
from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.limits import NON_FINITE, non_finite_fields
from peg_envs.task import EpisodeStart, PegTask, StepOutcome


def configure_twin(env: PegRealEnv, start: EpisodeStart) -> None:
    """``reset_hook`` for a digital twin: place the twin's hole where the sim env would put its true hole."""
    env.robot.configure(hole_position=start.hole.position, hole_yaw=start.hole.yaw, noise_seed=start.noise_seed)


class PegRealEnv(PrimitiveActions, PegEnvBase):
    """Peg insertion on a real robot, or its digital twin (id ``PegReal-v0``).

    .. rubric:: Description

    Peg insertion on a robot behind the :class:`~peg_envs.robots.base.Robot` interface (a physical arm, or the
    digital twin of :mod:`peg_envs.robots.twin`). Task, primitives, their exit conditions, the controller and the
    spaces are those of :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same code, :mod:`peg_envs.env_base`), so
    a policy trained in simulation runs here unchanged. What differs is the robot and what a real cell can know:
    the hole pose is only the configured **nominal** pose.

    .. rubric:: Action Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Tuple(Discrete(3), Box(9))``, ``action_parameter_sizes`` =
    (4, 4, 1), or a ready-made :class:`~peg_envs.primitives.Primitive`.

    .. rubric:: Observation Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Box(18)``, relative to the nominal hole.

    .. rubric:: Rewards

    ``10 ** (3 - d)`` measures ``d`` (cm) to the goal under the *nominal* hole (the true one is unknown), so it is
    an estimate, not the sim's reward; on success it counts the primitives left, as in the sim
    (``success_reward_to_go``, see :class:`~peg_envs.task.PegTask`).

    .. rubric:: Starting State

    Reset first stops the robot and, if the tip is below the start height, lifts it straight up along the hole
    axis (``retract``) so that it never drags the peg sideways out of the hole; then it calls ``reset_hook``, moves
    the tool to a start pose drawn from the seed exactly as the sim env draws it (same seed, same start pose), and
    tares the F/T sensor if the robot has ``tare()``. A non-finite reading after the move raises
    :class:`~peg_envs.robots.base.RobotFault`.

    .. rubric:: Episode End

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

    .. rubric:: Arguments

    ``robot``: a Robot, or the address (``"host:port"`` or ``(host, port)``) of a ``peg-robot-server``. The other
    keywords are declared in :mod:`peg_envs.config` (:data:`~peg_envs.config.REAL_SETTINGS`; the nominal hole and
    ``max_primitives`` are the sim env's):

    .. settings-table::

    .. rubric:: Version History

    * v0: the sim's primitives on any Robot, locally or through ``peg-robot-server``, on the sim's base
      (:mod:`peg_envs.env_base`); ``step`` also takes a ready-made ``Primitive``.
    """

    metadata = {"render_modes": []}
    robot: Any  # any Robot; the optional methods (tare, configure, reset_fault) are duck-typed

    def __init__(self, robot: Robot | str | tuple[str, int], **settings: Any) -> None:
        # Checked before connecting (the base builds the robot last): a bad value must fail here, naming itself.
        given = read_settings(REAL_SETTINGS, settings, type(self).__name__)
        real = RealConfig(**given.get(RealConfig, {}))
        task = real.task or PegTask()
        # the keywords replace the task's fields, so that the task stays the one place the limits are read from
        if real.safety_force is not None:
            task = dataclasses.replace(task, safety_force=real.safety_force)  # PegTask checks it
        if real.safety_torque is not None:
            task = dataclasses.replace(task, safety_torque=real.safety_torque)
        self._owns_robot = not isinstance(robot, Robot)
        primitive_config = real.primitive_config or PrimitiveConfig()
        # the client's own clock ends a primitive too: a frozen or creeping robot clock must not run it forever
        max_motion_time = 2.0 * primitive_config.timeout + 5.0
        super().__init__(lambda: _connect(robot, real.token, real.timeout, max_motion_time), task=task,
                         primitive_config=primitive_config,
                         episode=EpisodeConfig(**given.get(EpisodeConfig, {})))
        self.success_fn = real.success_fn
        self.retract = real.retract
        self.reset_hook = real.reset_hook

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



PegRealEnv.__doc__ = document_settings(PegRealEnv.__doc__, REAL_SETTINGS)


# VelocityActions comes first in the MRO, so its action interface replaces the PrimitiveActions of PegRealEnv
class PegRealVelocityEnv(VelocityActions, PegRealEnv):  # type: ignore[misc]
    """The continuous velocity-control baseline on a real robot or its twin: :class:`PegRealEnv` under the velocity
    action interface of :class:`~peg_envs.velocity.PegVelocityEnv`, so a policy trained on ``Peg<Task>Velocity-v0``
    runs here unchanged (not a registered id: construct it directly).

    Spaces, reward, reset, success and ``info`` are :class:`PegRealEnv`'s, the action and the truncation
    :class:`~peg_envs.velocity.PegVelocityEnv`'s: a twist ``Box(3 + len(rotation_axes))`` held for
    ``control_periods`` control periods with the controller's safety checks after every period, truncated after
    ``max_steps`` steps (default: the robot time of ``max_primitives`` full-speed primitives). Behind
    ``peg-robot-server`` every period is one round trip; the server's watchdog stops an arm whose client stalls.

    :param robot: as :class:`PegRealEnv`
    :param settings: the keywords of :class:`PegRealEnv` and ``control_periods``, ``rotation_axes``, ``max_steps``
        (:class:`~peg_envs.config.VelocityConfig`)
    """

    def __init__(self, robot: Robot | str | tuple[str, int], **settings: Any) -> None:
        own = {s.keyword for s in settings_of(VelocityConfig)}
        given = read_settings(settings_of(VelocityConfig), {k: v for k, v in settings.items() if k in own},
                              type(self).__name__)
        velocity = VelocityConfig(**given.get(VelocityConfig, {}))
        self.control_periods = velocity.control_periods
        self.rotation_axes = velocity.rotation_axes
        super().__init__(robot, **{k: v for k, v in settings.items() if k not in own})
        self._set_step_limit(velocity.max_steps)


def _connect(robot: Robot | str | tuple[str, int], token: str | None, timeout: float,
             max_motion_time: float = 60.0) -> Robot:
    """``robot`` itself, or a :class:`~peg_envs.robots.remote.RemoteRobot` connected to its address."""
    if isinstance(robot, Robot):
        return robot
    from peg_envs.robots.remote import RemoteRobot

    return RemoteRobot(robot, token=token, timeout=timeout, max_motion_time=max_motion_time)
