"""A Robot wrapper that enforces workspace, speed and force limits and latches every fault."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.limits import NON_FINITE, Limits, non_finite_fields, within_limits


class SafetyRobot(Robot):
    """Wrap any Robot with hard limits; on a violation it stops the robot and refuses to move until reset.

    Checks, in this order: before a twist is sent, the commanded speeds and the position it would reach
    after one control period (so a command never carries the tool out of the workspace); after every
    command and every :meth:`read_state`, the measured force, torque, speeds and position. Any violation,
    and any :class:`~peg_envs.robots.base.RobotFault` of the wrapped robot, latches a fault: the robot is
    stopped, :meth:`command_twist` and :meth:`move_to` raise RobotFault until :meth:`reset_fault` is called.
    :meth:`stop` and :meth:`read_state` always go through (stopping and looking are always safe);
    a violation seen by :meth:`read_state` latches the fault but returns the state instead of raising.
    A non-finite number (NaN, infinity) anywhere in a reading is a violation: a NaN force compares as
    "not above the limit", so it must never be read as no force. :meth:`tare` is refused while a fault is
    latched and while the force reads above ``max_tare_force``: zeroing the sensor under load would make
    the load read as zero and the force limit protect nothing.

    :param robot: the robot to guard
    :param workspace_low: lower corner of the box the tool point must stay in, base frame (m); None: unbounded
    :param workspace_high: upper corner of that box (m); None: unbounded
    :param max_linear_speed: largest commanded tool speed (m/s)
    :param max_angular_speed: largest commanded tool angular speed (rad/s)
    :param max_force: largest norm of the external force on the tool (N)
    :param max_torque: largest norm of the external torque on the tool (N m)
    :param measured_speed_factor: a measured speed above this multiple of its limit is a fault too
        (contact can make the measured speed overshoot the commanded one a little)
    :param max_tare_force: :meth:`tare` is refused while the norm of the force reading is above this (N); set it
        above what the untared sensor reads with the tool at rest and free of contact
    :param stop_horizon: seconds a commanded twist may go on after the command that sent it has returned, before
        anything stops it: behind ``peg-robot-server`` the watchdog period plus its latency, for an arm that keeps
        its last twist (a UR ``speedL``). None (default): the twist lasts one control period, for a caller that
        commands or stops every period itself. When set, a twist is refused unless the point the tool reaches
        under the stopping model below stays in the workspace
    :param stop_deceleration: deceleration of the stopping model (m/s^2): the smallest the arm brakes with, when
        stopped and when a twist is lowered (on a UR: the smaller of the ``speedL`` and ``speedStop`` accelerations)

    Stopping model (with ``stop_horizon``): from the state of the last reply, the tool first keeps the previous
    twist for the time since that reply; then the new twist for one control period plus ``stop_horizon``; then
    it brakes to rest in a straight line at ``stop_deceleration``, covering ``v^2 / (2 a)``. The end point of that
    path, for the commanded and for the measured velocity, must lie in the workspace.
    """

    def __init__(
        self,
        robot: Robot,
        workspace_low: Sequence[float] | np.ndarray | None = None,
        workspace_high: Sequence[float] | np.ndarray | None = None,
        max_linear_speed: float = 0.05,
        max_angular_speed: float = 0.5,
        max_force: float = 20.0,
        max_torque: float = 2.0,
        measured_speed_factor: float = 2.0,
        max_tare_force: float = 5.0,
        stop_horizon: float | None = None,
        stop_deceleration: float = 0.5,
    ) -> None:
        self.robot = robot
        for name, corner in (("workspace_low", workspace_low), ("workspace_high", workspace_high)):
            if corner is not None:
                values = np.asarray(corner, dtype=float)
                if values.shape != (3,) or not np.all(np.isfinite(values)):
                    raise ValueError(f"{name} must be 3 finite numbers (m), or None for unbounded; got {corner!r}")
        self.workspace_low = np.full(3, -np.inf) if workspace_low is None else np.asarray(workspace_low, dtype=float)
        self.workspace_high = np.full(3, np.inf) if workspace_high is None else np.asarray(workspace_high, dtype=float)
        if np.any(self.workspace_low > self.workspace_high):
            raise ValueError("workspace_low must be at most workspace_high on every axis")
        limits = {
            "max_linear_speed": max_linear_speed,
            "max_angular_speed": max_angular_speed,
            "max_force": max_force,
            "max_torque": max_torque,
            "measured_speed_factor": measured_speed_factor,
            "max_tare_force": max_tare_force,
            "stop_deceleration": stop_deceleration,
        }
        for name, value in limits.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number above 0, got {value!r}")
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.max_force = float(max_force)
        self.max_torque = float(max_torque)
        self.measured_speed_factor = float(measured_speed_factor)
        self.max_tare_force = float(max_tare_force)
        if stop_horizon is not None and not (isinstance(stop_horizon, (int, float)) and math.isfinite(stop_horizon)
                                             and stop_horizon >= 0):
            raise ValueError(f"stop_horizon must be a finite number of seconds, at least 0, or None; got {stop_horizon!r}")
        self.stop_horizon = None if stop_horizon is None else float(stop_horizon)
        self.stop_deceleration = float(stop_deceleration)
        # the linear twist last sent (an arm keeps it until told otherwise) and when its state came back (monotonic)
        self._persisting = np.zeros(3)
        self._persisting_since = 0.0
        # what every reading is checked against (the check the primitive controller runs every period)
        self._limits = Limits(self.max_force, self.max_torque, self.workspace_low.tolist(), self.workspace_high.tolist(),
                              max_speed=self.measured_speed_factor * self.max_linear_speed,
                              max_angular_speed=self.measured_speed_factor * self.max_angular_speed).floats()
        self.control_period = robot.control_period
        #: why the robot was stopped, or None while no fault is latched
        self.fault: str | None = None
        # The state after the last call predicts where a twist leads without an extra read per period.
        self._last: ToolState | None = None

    @property
    def faulted(self) -> bool:
        """Whether a fault is latched."""
        return self.fault is not None

    def _in_workspace(self, position: np.ndarray) -> bool:
        return bool(np.all(position >= self.workspace_low) and np.all(position <= self.workspace_high))

    @staticmethod
    def _non_finite(state: ToolState) -> str | None:
        bad = non_finite_fields(state)
        if not bad:
            return None
        return f"{NON_FINITE}: " + ", ".join(f"{name} {np.asarray(getattr(state, name)).tolist()}" for name in bad)

    def _violation(self, state: ToolState) -> str | None:
        try:
            if within_limits(state.floats(), self._limits):
                return None
        except (AttributeError, TypeError, ValueError):  # not float arrays of the right sizes: described below
            pass
        reason = self._non_finite(state)
        if reason is not None:
            return reason
        # within_limits' tests, one by one, to say which failed
        f2, t2, v2, w2 = (_squared_norm(getattr(state, name)) for name in ("force", "torque", "linear_velocity",
                                                                            "angular_velocity"))
        max_f2, max_t2, *_, max_v2, max_w2 = self._limits
        if not f2 <= max_f2:
            return f"force {math.sqrt(f2):.3g} N above the limit of {self.max_force} N"
        if not t2 <= max_t2:
            return f"torque {math.sqrt(t2):.3g} N m above the limit of {self.max_torque} N m"
        if not v2 <= max_v2:
            return f"measured speed {math.sqrt(v2):.3g} m/s above {self.measured_speed_factor} x the limit"
        if not w2 <= max_w2:
            return f"measured angular speed {math.sqrt(w2):.3g} rad/s above {self.measured_speed_factor} x the limit"
        if not self._in_workspace(np.asarray(state.position)):
            return f"tool at {np.round(state.position, 4).tolist()} m left the workspace"
        return "reading beyond the safety limits"

    def _trip(self, reason: str) -> RobotFault:
        if self.fault is None:
            self.fault = reason
        self._persisting = np.zeros(3)
        self._last = self.robot.stop()
        return RobotFault(f"safety stop: {reason}")

    def _refuse_if_faulted(self) -> None:
        if self.fault is not None:
            raise RobotFault(f"safety stop latched ({self.fault}); call reset_fault() after making the cell safe")

    def _checked(self, state: ToolState) -> ToolState:
        self._last = state
        reason = self._violation(state)
        if reason is not None:
            raise self._trip(reason)
        return state

    def read_state(self) -> ToolState:
        state = self._last = self.robot.read_state()
        reason = self._violation(state)
        if reason is not None and self.fault is None:
            self._trip(reason)
        return state

    def command_twist(self, twist: np.ndarray) -> ToolState:
        self._refuse_if_faulted()
        twist = np.asarray(twist, dtype=float)
        if twist.shape != (6,) or not np.all(np.isfinite(twist)):
            raise self._trip(f"malformed twist {twist.tolist()}")
        if np.linalg.norm(twist[:3]) > self.max_linear_speed:
            raise self._trip(f"commanded speed above the limit of {self.max_linear_speed} m/s")
        if np.linalg.norm(twist[3:]) > self.max_angular_speed:
            raise self._trip(f"commanded angular speed above the limit of {self.max_angular_speed} rad/s")
        current = self._last if self._last is not None else self.read_state()
        reason = self._non_finite(current)
        if reason is not None:
            raise self._trip(reason)
        if self.stop_horizon is None:
            if not self._in_workspace(np.asarray(current.position) + twist[:3] * self.control_period):
                raise self._trip(f"command would leave the workspace from {np.round(current.position, 4).tolist()} m")
        else:
            reason = self._stop_path_leaves(current, twist[:3], self.stop_horizon)
            if reason is not None:
                raise self._trip(reason)
        try:
            state = self.robot.command_twist(twist)
        except RobotFault as error:
            raise self._trip(f"robot fault: {error}") from error
        self._persisting, self._persisting_since = twist[:3].copy(), time.monotonic()
        return self._checked(state)

    def _stop_path_leaves(self, current: ToolState, linear: np.ndarray, stop_horizon: float) -> str | None:
        """Why the stopping model takes the tool out of the workspace under ``linear``, or None if it does not."""
        if not np.any(linear):
            return None  # a zero twist is a stop: braking is never refused
        horizon = self.control_period + stop_horizon
        # since the last reply the arm has gone on with the previous twist (at most for the horizon it was checked for)
        since = min(max(time.monotonic() - self._persisting_since, 0.0), horizon)
        start = np.asarray(current.position, dtype=float) + self._persisting * since
        for velocity in (linear, np.asarray(current.linear_velocity, dtype=float)):
            speed = float(np.linalg.norm(velocity))
            end = start + velocity * (horizon + speed / (2.0 * self.stop_deceleration))
            if not self._in_workspace(end):
                return (f"command would leave the workspace before a stop could end it (from "
                        f"{np.round(start, 4).tolist()} m at {speed:.3g} m/s, {horizon:.3g} s and braking)")
        return None

    def stop(self) -> ToolState:
        self._persisting = np.zeros(3)
        self._last = self.robot.stop()
        return self._last

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        self._refuse_if_faulted()
        target = np.concatenate([np.ravel(np.asarray(position, dtype=float)), np.ravel(np.asarray(quaternion, dtype=float))])
        if target.shape != (7,) or not np.all(np.isfinite(target)):
            raise self._trip(f"malformed move_to target {target.tolist()}")
        if not self._in_workspace(np.asarray(position, dtype=float)):
            raise self._trip(f"move_to target {np.asarray(position).tolist()} m outside the workspace")
        self._persisting = np.zeros(3)  # moveL begins with a stop
        try:
            state = self.robot.move_to(position, quaternion)
        except RobotFault as error:
            raise self._trip(f"robot fault: {error}") from error
        return self._checked(state)

    def tare(self) -> ToolState:
        """Zero the wrapped robot's F/T sensor if it has one; only while no fault is latched and the force reads
        at most ``max_tare_force`` (else RobotFault, and nothing is zeroed). A non-finite reading latches a fault."""
        self._refuse_if_faulted()
        state = self._last = self.robot.read_state()
        reason = self._non_finite(state)
        if reason is not None:
            raise self._trip(reason)
        force = float(np.linalg.norm(state.force))
        if not force <= self.max_tare_force:
            raise RobotFault(
                f"tare refused: the force reads {force:.3g} N, above max_tare_force = {self.max_tare_force} N; "
                "zeroing under load would hide the load (unload the tool, or raise max_tare_force)"
            )
        tare = getattr(self.robot, "tare", None)
        if tare is not None:
            tare()
        self._last = self.robot.read_state()
        return self._last

    def configure(self, **kwargs: Any) -> ToolState:
        """Forward to the wrapped robot's ``configure`` (a digital twin's hole pose); refused while faulted."""
        self._refuse_if_faulted()
        configure = getattr(self.robot, "configure", None)
        if configure is None:
            raise NotImplementedError(f"{type(self.robot).__name__} has no configure()")
        self._last = configure(**kwargs)
        return self._last

    def reset_fault(self) -> ToolState:
        """Clear the latched fault (an explicit decision of the operator or the calling code) and return the state."""
        self.fault = None
        reset = getattr(self.robot, "reset_fault", None)
        self._last = reset() if reset is not None else self.robot.read_state()
        return self._last

    def close(self) -> None:
        self.robot.close()


def _squared_norm(vector: np.ndarray) -> float:
    x, y, z = np.asarray(vector, dtype=float).tolist()
    return x * x + y * y + z * z
