"""The digital twin: the simulation's MuJoCo robot, built by the factory the sim env uses, servable by
``peg-robot-server --robot mujoco``, with its true hole pose settable over the bridge.

A real cell knows only the nominal hole pose; the twin must also be told where its (simulated) hole truly
is, or a twin episode could not match a sim episode. :meth:`DigitalTwin.configure` does that, and
:func:`peg_envs.real.configure_twin` calls it from :class:`~peg_envs.real.PegRealEnv`'s reset with the
hole pose drawn from the env's seed exactly as the sim env draws its true hole.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from peg_envs.config import EthernetConfig, SceneConfig, WaterproofConfig, read_settings, settings_of
from peg_envs.geometry import PegShape, resolve_shape
from peg_envs.robots.base import Robot, RobotFault, ToolState


class DigitalTwin(Robot):
    """A :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` with the small extra API a served twin needs, and the
    fault behaviour of a real controller.

    A fault (the simulation went unstable, MuJoCo reset or warned about its state) is latched:
    :meth:`command_twist`, :meth:`move_to`, :meth:`configure` and :meth:`tare` raise
    :class:`~peg_envs.robots.base.RobotFault` until :meth:`reset_fault`, which also resets the physics if they
    broke. :meth:`stop` and :meth:`read_state` always go through. Every call that steps the physics checks that the
    clock advanced by exactly the stepped time and that MuJoCo's warning counters did not move: MuJoCo resets a
    diverged state itself (and rewinds the clock), which a clock test alone misses when the reset comes early in
    the period. A non-finite twist, and a non-finite or out-of-workspace :meth:`move_to` target, are refused
    with RobotFault before the simulation is touched (nothing moved, so nothing is latched).

    :param robot: the simulated robot
    :param workspace_low: lower corner of the box a :meth:`move_to` target must lie in, base frame (m); the default
        stays well inside the simulated actuators' set-point range of 1 m
    :param workspace_high: upper corner of that box (m)
    """

    def __init__(self, robot: Any, workspace_low: Sequence[float] = (-0.5, -0.5, -0.5),
                 workspace_high: Sequence[float] = (0.5, 0.5, 0.5)) -> None:
        self.robot = robot
        self.control_period = robot.control_period
        self.workspace_low = np.asarray(workspace_low, dtype=float)
        self.workspace_high = np.asarray(workspace_high, dtype=float)
        if (self.workspace_low.shape != (3,) or self.workspace_high.shape != (3,)
                or not np.all(np.isfinite(self.workspace_low)) or not np.all(np.isfinite(self.workspace_high))
                or np.any(self.workspace_low > self.workspace_high)):
            raise ValueError("workspace_low and workspace_high must be 3 finite numbers each, low <= high (m)")
        #: why the twin stopped, or None while no fault is latched
        self.fault: str | None = None
        self._hole: tuple[np.ndarray, float] = (np.zeros(3), 0.0)

    # --- the fault latch ----------------------------------------------------------------------------------
    def _refuse_if_faulted(self) -> None:
        if self.fault is not None:
            raise RobotFault(f"twin fault latched ({self.fault}); call reset_fault()")

    def _latch(self, reason: str) -> RobotFault:
        if self.fault is None:
            self.fault = reason
        return RobotFault(reason)

    def _stepped(self, call: Any, seconds: float) -> ToolState:
        """Run ``call`` (which steps the physics ``seconds`` long); latch a fault if it raised or if MuJoCo reset
        or warned meanwhile."""
        data = getattr(self.robot, "data", None)
        if data is None:  # not a MuJoCo robot: only its own faults
            try:
                return call()
            except RobotFault as error:
                raise self._latch(str(error)) from error
        warnings, start = data.warning.number.tolist(), data.time
        try:
            state = call()
        except RobotFault as error:
            raise self._latch(str(error)) from error
        # half a time step of slack: the clock is a sum of floats
        slack = 0.5 * self.robot.model.opt.timestep
        if data.warning.number.tolist() != warnings or abs(data.time - (start + seconds)) > slack:
            self.robot.fault = self.robot.fault or "simulation unstable: MuJoCo reset or warned about its state"
            raise self._latch(self.robot.fault)
        return state

    def reset_fault(self) -> ToolState:
        """Clear the latched fault; if the simulation itself broke, reset its physics (the hole stays where it is)."""
        self.fault = None
        if getattr(self.robot, "fault", None) is not None:
            self.robot.set_hole_pose(*self._hole)
        return self.robot.read_state()

    # --- twin API ------------------------------------------------------------------------------------------
    def configure(
        self, hole_position: Sequence[float] | np.ndarray, hole_yaw: float = 0.0, noise_seed: int | None = None
    ) -> ToolState:
        """Place the hole (top-surface centre (m), yaw (rad)) and reseed the sensor noise; resets the physics.
        Refused while a fault is latched: a reset of the episode is no fault reset."""
        self._refuse_if_faulted()
        position = np.asarray(hole_position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)) or not np.isfinite(hole_yaw):
            raise ValueError("hole_position must be 3 finite numbers and hole_yaw finite")
        self.robot.set_hole_pose(position, float(hole_yaw))
        self._hole = (position.copy(), float(hole_yaw))
        self.robot.seed(noise_seed)
        return self.robot.read_state()

    def tare(self) -> ToolState:
        """Zero the simulated F/T sensor at the current reading."""
        self._refuse_if_faulted()
        self.robot.tare()
        return self.robot.read_state()

    def read_state(self) -> ToolState:
        return self.robot.read_state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self._refuse_if_faulted()
        twist = np.asarray(twist, dtype=float)
        if twist.shape != (6,) or not np.all(np.isfinite(twist)):
            raise RobotFault(f"twist refused: {twist.tolist()} is not 6 finite numbers")
        return self._stepped(lambda: self.robot.command_twist(twist), self.control_period)

    def stop(self) -> ToolState:
        """Stop (always safe to call: it latches what it finds and never raises for it)."""
        data = getattr(self.robot, "data", None)
        if data is None or self.fault is not None or getattr(self.robot, "fault", None) is not None:
            return self.robot.stop()  # a faulted simulation is not stepped
        warnings, start = data.warning.number.tolist(), data.time
        state = self.robot.stop()
        seconds = self.control_period * self.robot.stop_periods
        if (self.robot.fault is not None or data.warning.number.tolist() != warnings
                or abs(data.time - (start + seconds)) > 0.5 * self.robot.model.opt.timestep):
            self.robot.fault = self.robot.fault or "simulation unstable: MuJoCo reset or warned about its state"
            self._latch(self.robot.fault)
        return state

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self._refuse_if_faulted()
        position, quaternion = np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float)
        if position.shape != (3,) or quaternion.shape != (4,) or not (np.all(np.isfinite(position))
                                                                      and np.all(np.isfinite(quaternion))):
            raise RobotFault(f"move_to refused: target {position.tolist()} {quaternion.tolist()} is not finite")
        norm = float(np.linalg.norm(quaternion))
        if not 0.5 < norm < 2.0:
            raise RobotFault(f"move_to refused: a quaternion of norm {norm:.3g} is no rotation")
        if np.any(position < self.workspace_low) or np.any(position > self.workspace_high):
            raise RobotFault(f"move_to refused: target {position.tolist()} m outside the twin's workspace")
        return self._stepped(lambda: self.robot.move_to(position, quaternion), self.control_period)

    def close(self) -> None:
        self.robot.close()


def make_twin(shape: str | PegShape | WaterproofConfig | EthernetConfig = SceneConfig.shape,
              hole_position: Sequence[float] | None = None,
              hole_yaw: float = 0.0, reality_gap: Any = None, gap_severity: float = 1.0,
              gap_overrides: dict[str, Any] | None = None, **scene: Any) -> DigitalTwin:
    """The twin of ``PegInHoleEnv(shape, ...)``: the sim's robot from the same factory,
    :func:`~peg_envs.robots.mujoco_robot.make_sim_robot`, with the scene keywords the sim env gives it
    (:class:`~peg_envs.config.SceneConfig`: ``hole_size``, ``clearance``, ``hole_depth``, ``peg_length``,
    ``robot_kwargs``).

    :param shape: "square", "triangle", "pentagon", "round", "round_tight", "waterproof", "ethernet" (the tasks of
        ``Peg<Task>-v0``, docs/envs/connectors.md for the last three), a :class:`~peg_envs.geometry.PegShape` or a
        connector of :mod:`peg_envs.scenes.connector`
    :param hole_position: initial true position of the hole's top-surface centre (m); ``None``: the origin, the
        sim env's default nominal hole
    :param hole_yaw: initial true yaw of the hole (rad)
    :param reality_gap: a preset of :mod:`peg_envs.robots.reality_gap` ("none", "default", "hard"), a
        :class:`~peg_envs.robots.reality_gap.RealityGapConfig` or a mapping of its keywords; ``None``: none, the
        training simulator itself
    :param gap_severity: every perturbation of the gap scaled from none (0) through the preset (1) and beyond
    :param gap_overrides: keywords of :class:`~peg_envs.robots.reality_gap.RealityGapConfig` replacing the preset's
    """
    from peg_envs.robots.mujoco_robot import make_sim_robot  # imports mujoco

    given = read_settings(settings_of(SceneConfig), {"shape": shape, **scene}, "make_twin")
    config = SceneConfig(**given.get(SceneConfig, {}))
    from peg_envs.robots.reality_gap import gap_config, make_gap_robot

    gap = gap_config(reality_gap, gap_severity, **(gap_overrides or {}))
    kwargs = {"hole_depth": config.hole_depth, "peg_length": config.peg_length, **(config.robot_kwargs or {})}
    if gap.is_none:  # the training simulator itself, bit for bit
        robot = make_sim_robot(config.shape, hole_size=config.hole_size, clearance=config.clearance, **kwargs)
    else:
        robot = make_gap_robot(resolve_shape(config.shape, config.hole_size, config.clearance), gap, **kwargs)
    twin = DigitalTwin(robot)
    twin.configure(np.zeros(3) if hole_position is None else hole_position, hole_yaw)
    return twin
