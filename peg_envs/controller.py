"""The one primitive controller: runs any :class:`~peg_envs.primitives.Primitive` on any
:class:`~peg_envs.robots.base.Robot` until it exits, using nothing but the Robot interface.

Exit conditions, tested after every control period in this order:

* ``"fault"``: the robot raised :class:`~peg_envs.robots.base.RobotFault` (a simulation gone unstable, a
  real robot's protective stop), or reported a non-finite number (NaN, infinity) anywhere in its state, which
  is a broken sensor or driver: the robot is then stopped and the detail starts with :data:`NON_FINITE`;
* ``"safety"``: the external force exceeds ``safety_force`` or the torque ``safety_torque`` (far above any
  f_lim), or the tool leaves the workspace;
* ``"force"``: the wrench projected on the commanded motion exceeds f_lim, ``|<v_d, F_ext>| / |v_d| > f_lim``
  (for a rotation, the torque about the axis over the primitive's lever arm);
* ``"travel"``: the tool has moved the travel limit from where the primitive started (distance for a
  translation or insertion, rotation angle for a rotation);
* ``"timeout"``: the primitive has run for its time-out;
* ``"no_motion"``: the commanded twist is zero (nothing is run);
* ``"held"``: only from :meth:`PrimitiveController.hold` (velocity control): the twist ran its periods.

Near the travel limit the commanded speed falls to ``remaining / (approach_periods * control_period)``,
so that a free motion comes to rest at the limit (within ``travel_tolerance`` of it) instead of coasting
past it on the impedance's momentum: free translations move 25 mm and free rotations 4 degrees, exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from peg_envs.config import TaskConfig
from peg_envs.primitives import Primitive
from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.limits import NON_FINITE, Limits, non_finite_fields, within_limits
from peg_envs.rotations import quat_angle, quat_conj, quat_mul, quat_mul_floats

#: default external force (N) and torque (N m) that stop any primitive, far above the 5 N f_lim bound
SAFETY_FORCE = TaskConfig.safety_force
SAFETY_TORQUE = TaskConfig.safety_torque
#: default largest tilt of the tool from vertical (rad)
MAX_TILT = TaskConfig.max_tilt
__all__ = ["MAX_TILT", "NON_FINITE", "SAFETY_FORCE", "SAFETY_TORQUE", "PrimitiveController", "PrimitiveResult",
           "Workspace", "non_finite_fields"]


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box (robot base frame) the tool point must stay in, and the largest tilt from vertical.

    :param low: lower corner (m), shape (3,)
    :param high: upper corner (m), shape (3,)
    :param max_tilt: largest angle between the tool axis and the vertical (rad)
    """

    low: np.ndarray
    high: np.ndarray
    max_tilt: float = MAX_TILT

    def violation(self, state: ToolState) -> str | None:
        """Why ``state`` is outside the workspace, or ``None``."""
        x, y, z = state.position.tolist()
        (x0, y0, z0), (x1, y1, z1) = np.asarray(self.low, dtype=float).tolist(), np.asarray(self.high, dtype=float).tolist()
        if not (x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1):
            return f"tool left the workspace at {np.round(state.position * 1e3, 1)} mm"
        _, qx, qy, _ = state.quaternion.tolist()
        # cos(tilt) is the z component of the rotated tool axis: 1 - 2 (x^2 + y^2)
        if not 1.0 - 2.0 * (qx * qx + qy * qy) >= math.cos(self.max_tilt):  # "not >=": a NaN tilt is a violation too
            return "tool tilted beyond the workspace limit"
        return None


@dataclass(frozen=True)
class PrimitiveResult:
    """What happened when a primitive ran.

    :param exit_reason: one of the exit reasons of the module docstring
    :param travel: distance (m) or angle (rad) moved from the start, measured at the exit
    :param duration: robot time the primitive took (s)
    :param steps: number of control periods
    :param state: tool state after the final stop
    :param detail: human-readable detail of a safety stop or fault, else ``""``
    """

    exit_reason: str
    travel: float
    duration: float
    steps: int
    state: ToolState
    detail: str = ""


class _StatesAsFloats:
    """A robot's :meth:`~Robot.command_twist` as the controller's loop calls it: the twist as six floats in, the state's
    floats out; the state itself is kept, so that an exit hands on what the robot returned, extras included."""

    def __init__(self, robot: Robot, start: ToolState) -> None:
        self.robot = robot
        self.state = start

    def command(self, twist: tuple[float, ...]) -> tuple[float, ...]:
        self.state = self.robot.command_twist(np.array(twist))
        return self.state.floats()

    def state_of(self, values: tuple[float, ...]) -> ToolState:
        return self.state


def _period_stepper(robot: Robot, start: ToolState) -> tuple[Callable[[tuple[float, ...]], tuple[float, ...]],
                                                             Callable[[tuple[float, ...]], ToolState]]:
    """What the controller's loop calls each control period (twist floats -> state floats), and how it gets the
    :class:`ToolState` of those floats when it exits.

    A robot whose class has a ``command_twist_floats`` method (the simulated one: optional, like ``tare``) returns the
    floats and makes no ToolState a period; any other robot runs through its ``command_twist``. The method is looked
    up on the class, so that a wrapper that hands on unknown attributes (``__getattr__``) keeps its own
    ``command_twist`` in the loop.
    """
    if getattr(type(robot), "command_twist_floats", None) is not None:
        return robot.command_twist_floats, ToolState.from_floats  # type: ignore[attr-defined]
    states = _StatesAsFloats(robot, start)
    return states.command, states.state_of


class PrimitiveController:
    """Executes primitives on a robot.

    :param robot: any :class:`Robot`
    :param workspace: where the tool must stay (``None``: anywhere)
    :param safety_force: external force that stops any primitive (N), far above the 5 N f_lim bound
    :param safety_torque: external torque that stops any primitive (N m)
    :param approach_periods: time constant, in control periods, of the slow-down before the travel limit
    :param travel_tolerance: fraction of the travel limit short of it that counts as reaching it
    """

    def __init__(self, robot: Robot, workspace: Workspace | None = None, safety_force: float = SAFETY_FORCE,
                 safety_torque: float = SAFETY_TORQUE, approach_periods: float = 2.0, travel_tolerance: float = 1e-3) -> None:
        self.robot = robot
        self.workspace = workspace
        self.safety_force = safety_force
        self.safety_torque = safety_torque
        self.approach_periods = approach_periods
        self.travel_tolerance = travel_tolerance

    def run(self, primitive: Primitive) -> PrimitiveResult:
        robot = self.robot
        twist = np.asarray(primitive.twist, dtype=np.float64)
        rotation = primitive.is_rotation
        motion = twist[3:] if rotation else twist[:3]
        speed = float(np.linalg.norm(motion))
        start = robot.read_state()
        if speed == 0.0:
            return PrimitiveResult("no_motion", 0.0, 0.0, 0, start)
        bad_fields = non_finite_fields(start)
        if bad_fields:  # nothing sensible can be measured from a NaN start: do not move
            return PrimitiveResult("fault", 0.0, 0.0, 0, robot.stop(), f"{NON_FINITE}: {bad_fields}")
        ux, uy, uz = (motion / speed).tolist()
        # compare the projection with f_lim in N: a torque (rotation) counts at the lever arm
        limit = primitive.f_lim * primitive.lever_arm if rotation else primitive.f_lim
        approach = speed * robot.control_period * self.approach_periods
        travel_limit = primitive.travel_limit
        done_at = travel_limit * (1.0 - self.travel_tolerance)
        p0, q0_inv, t0 = start.position, quat_conj(start.quaternion), start.time
        x0, y0, z0 = p0.tolist()
        q0_inv_floats = tuple(q0_inv.tolist())
        timeout = primitive.timeout
        limits = self.limits()
        command, state_of = _period_stepper(robot, start)
        cruise = tuple(twist.tolist())
        t_x, t_y, t_z, t_rx, t_ry, t_rz = cruise
        travel, steps, reason, detail = 0.0, 0, "timeout", ""
        state, values = start, None
        try:
            while True:
                remaining = travel_limit - travel
                if remaining >= approach:
                    values = command(cruise)
                else:
                    f = max(remaining / approach, 0.0)
                    values = command((t_x * f, t_y * f, t_z * f, t_rx * f, t_ry * f, t_rz * f))
                steps += 1
                if not within_limits(values, limits):
                    state = state_of(values)
                    detail = self.safety_violation(state)  # says what broke
                    reason = "fault" if detail.startswith(NON_FINITE) else "safety"
                    break
                px, py, pz, qw, qx, qy, qz, _, _, _, _, _, _, fx, fy, fz, tx, ty, tz, time = values
                if rotation:
                    if abs(ux * tx + uy * ty + uz * tz) > limit:
                        reason = "force"
                        break
                    travel = quat_angle(quat_mul_floats(q0_inv_floats, (qw, qx, qy, qz)))
                else:
                    if abs(ux * fx + uy * fy + uz * fz) > limit:
                        reason = "force"
                        break
                    travel = math.sqrt((px - x0) ** 2 + (py - y0) ** 2 + (pz - z0) ** 2)
                if travel >= done_at:
                    reason = "travel"
                    break
                if time - t0 >= timeout:
                    reason = "timeout"
                    break
            state = robot.stop()
        except RobotFault as err:
            reason, detail = "fault", str(err)
            if values is not None:  # the state of the last period that ran
                state = state_of(values)
        if rotation:
            travel = quat_angle(quat_mul(q0_inv, state.quaternion))
        else:
            d = state.position - p0
            travel = math.sqrt(d @ d)
        return PrimitiveResult(reason, travel, state.time - t0, steps, state, detail)

    def hold(self, twist: np.ndarray, periods: int) -> PrimitiveResult:
        """Command one twist for ``periods`` control periods: continuous velocity control.

        The safety checks of :meth:`run` apply after every period (a violation stops the robot, reason
        ``"safety"``); there is no force limit, travel limit or final stop, so consecutive holds make one
        continuous motion. The reason is ``"held"`` when all periods ran, ``"fault"`` on a
        :class:`RobotFault`; ``travel`` is the distance the tool point moved (m).
        """
        robot = self.robot
        twist = np.asarray(twist, dtype=np.float64)
        start = state = robot.read_state()
        steps, reason, detail = 0, "held", ""
        limits = self.limits()
        try:
            for _ in range(periods):
                state = robot.command_twist(twist)
                steps += 1
                if not within_limits(state.floats(), limits):
                    detail = self.safety_violation(state)
                    reason = "fault" if detail.startswith(NON_FINITE) else "safety"
                    state = robot.stop()
                    break
        except RobotFault as err:
            reason, detail = "fault", str(err)
        d = state.position - start.position
        return PrimitiveResult(reason, math.sqrt(d @ d), state.time - start.time, steps, state, detail)

    def limits(self) -> tuple[float, ...]:
        """The safety limits (wrench, workspace, tilt) as :func:`~peg_envs.robots.limits.within_limits` reads them."""
        ws = self.workspace
        if ws is None:
            return Limits(self.safety_force, self.safety_torque).floats()
        return Limits(self.safety_force, self.safety_torque, ws.low, ws.high, ws.max_tilt).floats()

    def safety_violation(self, state: ToolState) -> str:
        """Why ``state`` breaks the safety limits (wrench, workspace), or ``""`` if it does not."""
        values = state.floats()
        if within_limits(values, self.limits()):
            return ""
        fx, fy, fz, tx, ty, tz = values[13:19]
        f2, t2 = fx * fx + fy * fy + fz * fz, tx * tx + ty * ty + tz * tz
        if not (f2 <= self.safety_force**2 and t2 <= self.safety_torque**2):
            if not math.isfinite(f2 + t2):
                return f"{NON_FINITE}: wrench {state.wrench.tolist()}"
            return f"external wrench {np.round(state.wrench, 2)} beyond the safety limits"
        bad = non_finite_fields(state)
        if bad:
            return f"{NON_FINITE}: {bad}"
        return (self.workspace.violation(state) if self.workspace is not None else None) or "beyond the safety limits"
