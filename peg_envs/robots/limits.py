"""Checks of a tool state, shared by the primitive controller and the robot-side layers (safety layer, server):
the per-period limit check :func:`within_limits` and the names of non-finite readings, :func:`non_finite_fields`.

A non-finite number (NaN, infinity) in a reading is a broken sensor or driver, never a value within limits: a NaN
force compares as "not above the limit", so every comparison here is written so that a NaN fails it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from peg_envs.robots.base import STATE_FIELDS, ToolState

#: how a message on a NaN or infinite reading from the robot begins
NON_FINITE = "non-finite reading from the robot"
_UNBOUNDED = (-math.inf, -math.inf, -math.inf)


def non_finite_fields(state: ToolState, extras: bool = False) -> list[str]:
    """Names of the fields of ``state`` holding NaN or infinity; empty if none.

    :param state: the reading
    :param extras: check the numeric entries of ``state.extras`` too (named ``extras['key']``); entries that are not
        numbers (strings and the like) are skipped
    """
    try:
        # NaN and infinities survive a sum; a finite sum that overflows only takes the slow path
        finite = math.isfinite(sum(state.floats()))
    except (AttributeError, TypeError):  # fields that are not float arrays: the slow path says which
        finite = False
    bad: list[str] = []
    if not finite:
        bad = [name for name in STATE_FIELDS if not np.all(np.isfinite(np.asarray(getattr(state, name), dtype=float)))]
        if not math.isfinite(float(state.time)):
            bad.append("time")
    if extras:
        for key, value in state.extras.items():
            try:
                finite = bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
            except (TypeError, ValueError):
                continue
            if not finite:
                bad.append(f"extras[{key!r}]")
    return bad


@dataclass(frozen=True)
class Limits:
    """Bounds a tool state must stay within after every control period; an infinite bound is no bound.

    :param max_force: largest norm of the external force (N)
    :param max_torque: largest norm of the external torque (N m)
    :param low: lower corner of the box the tool point must stay in, base frame (m)
    :param high: upper corner of that box (m)
    :param max_tilt: largest angle between the tool axis and the vertical (rad); ``math.inf``: any
    :param max_speed: largest measured tool speed (m/s)
    :param max_angular_speed: largest measured tool angular speed (rad/s)
    """

    max_force: float = math.inf
    max_torque: float = math.inf
    low: Sequence[float] | np.ndarray = _UNBOUNDED
    high: Sequence[float] | np.ndarray = (math.inf, math.inf, math.inf)
    max_tilt: float = math.inf
    max_speed: float = math.inf
    max_angular_speed: float = math.inf

    def floats(self) -> tuple[float, ...]:
        """The 11 plain floats :func:`within_limits` compares with: squared force and torque, the box's corners, the
        cosine of the largest tilt (-inf for any), squared speeds."""
        min_cos_tilt = -math.inf if self.max_tilt == math.inf else math.cos(self.max_tilt)
        return (self.max_force**2, self.max_torque**2, *(float(v) for v in self.low), *(float(v) for v in self.high),
                min_cos_tilt, self.max_speed**2, self.max_angular_speed**2)


def within_limits(values: Sequence[float], limits: Sequence[float]) -> bool:
    """Whether a tool state, as its 20 floats (:meth:`~peg_envs.robots.base.ToolState.floats`), is finite and within
    ``limits`` (:meth:`Limits.floats`): the check after every control period, in plain floats because numpy's
    per-call overhead would cost more than the comparisons."""
    px, py, pz, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, time = values
    max_f2, max_t2, x0, y0, z0, x1, y1, z1, min_cos_tilt, max_v2, max_w2 = limits
    # NaN and infinities survive the sum and fail every comparison; cos(tilt) is the z component of the rotated
    # tool axis, 1 - 2 (x^2 + y^2)
    return (
        fx * fx + fy * fy + fz * fz <= max_f2
        and tx * tx + ty * ty + tz * tz <= max_t2
        and math.isfinite(time + px + py + pz + qw + qx + qy + qz + vx + vy + vz + wx + wy + wz)
        and x0 <= px <= x1 and y0 <= py <= y1 and z0 <= pz <= z1
        and 1.0 - 2.0 * (qx * qx + qy * qy) >= min_cos_tilt
        and vx * vx + vy * vy + vz * vz <= max_v2
        and wx * wx + wy * wy + wz * wz <= max_w2
    )
