"""Unit-quaternion helpers in MuJoCo's ``(w, x, y, z)`` order.

Rotations go through MuJoCo's own C functions (``mju_rotVecQuat``, ``mju_quat2Mat``), an order of magnitude
cheaper than the same maths in numpy's small-array calls, and the observation rotates five
vectors per primitive. They need only the ``mujoco`` package, not a model, so robots that are not simulated
use them as well.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np


def quat_mul_floats(a: np.ndarray | Sequence[float], b: np.ndarray | Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``) as a tuple: in plain floats, it costs less than
    building an array, which matters where it runs every control period."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_mul(a: np.ndarray | Sequence[float], b: np.ndarray | Sequence[float]) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``); plain floats in are the fastest."""
    return np.array([*quat_mul_floats(a, b)])


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector ``v`` by unit quaternion ``q``."""
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=np.float64), np.asarray(q, dtype=np.float64))
    return out


def quat_rotate_rows(q: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate each row of ``vectors`` (n, 3) by unit quaternion ``q``: one rotation matrix, one matmul."""
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(q, dtype=np.float64))
    return np.asarray(vectors, dtype=np.float64) @ matrix.reshape(3, 3).T


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle, rad) to a unit quaternion."""
    angle = math.sqrt(float(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))
    if angle < 1e-12:
        return np.array([1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]) / math.sqrt(1.0 + 0.25 * angle * angle)
    s = math.sin(0.5 * angle) / angle
    return np.array([math.cos(0.5 * angle), r[0] * s, r[1] * s, r[2] * s])


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Unit quaternion to the rotation vector of the shortest rotation (angle in [0, pi], rad)."""
    w = float(q[0])
    v = np.asarray(q[1:], dtype=float)
    if w < 0.0:  # q and -q are the same rotation; take the one with angle <= pi
        w, v = -w, -v
    s = math.sqrt(float(v @ v))
    if s < 1e-12:
        return 2.0 * v
    return v * (2.0 * math.atan2(s, w) / s)


def quat_angle(q: np.ndarray | Sequence[float]) -> float:
    """Rotation angle of a unit quaternion (rad, in [0, pi])."""
    s = math.sqrt(float(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]))
    return 2.0 * math.atan2(s, abs(float(q[0])))


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion of a rotation by ``yaw`` (rad) about the z axis."""
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


def quat_to_euler_zyx(q: np.ndarray) -> np.ndarray:
    """Angles (roll, pitch, yaw) (rad) with ``R = Rz(yaw) Ry(pitch) Rx(roll)``, the order of the sim's hinge chain."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])

