"""A scripted policy that knows the true hole pose: the reference that shows the task is solvable.

Every free translation moves exactly the travel limit (25 mm) and every free rotation exactly 4 degrees,
so the policy reaches an arbitrary offset ``e`` with steps of fixed length ``L``: one full step along ``e``
while ``|e| >= 2 L``, then two steps ``a`` and ``e - a`` with ``|a| = |e - a| = L`` (``a`` is ``e / 2``
plus a perpendicular part). Rotations compose in the same way to first order, and the policy re-measures
the residual after every primitive. Then it inserts.
"""

from __future__ import annotations

import math

import numpy as np

from peg_envs.geometry import PegShape
from peg_envs.primitives import F_LIM_MAX, PrimitiveConfig, PrimitiveType
from peg_envs.robots.base import ToolState
from peg_envs.rotations import quat_conj, quat_mul, quat_to_euler_zyx, quat_to_rotvec, yaw_quat
from peg_envs.task import HolePose


def _step_towards(error: np.ndarray, step: float) -> np.ndarray:
    """Displacement of length ``step`` that leaves a residual reachable in whole steps."""
    dist = float(np.linalg.norm(error))
    unit = error / dist
    if dist >= 2.0 * step or abs(dist - step) < 1e-3 * step:
        return unit * step
    # two equal steps a and e - a: a = e/2 + h n, with n perpendicular to e
    helper = np.array([0.0, 0.0, 1.0]) if abs(unit[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(unit, helper)
    normal /= np.linalg.norm(normal)
    return 0.5 * error + normal * math.sqrt(max(step * step - 0.25 * dist * dist, 0.0))


class ScriptedPolicy:
    """Aligns the yaw, moves above the true hole, inserts.

    :param shape: the peg-hole pair (its symmetry picks the nearest matching yaw)
    :param config: the primitive constants of the env
    :param angle_tolerance: residual orientation error accepted before moving (rad)
    :param position_tolerance: residual position error accepted before inserting (m)
    :param approach_height: height above the hole's top surface from which to insert (m)
    """

    def __init__(self, shape: PegShape, config: PrimitiveConfig | None = None,
                 angle_tolerance: float = math.radians(0.1), position_tolerance: float = 1e-4,
                 approach_height: float = 0.002) -> None:
        self.shape = shape
        self.config = config or PrimitiveConfig()
        self.angle_tolerance = angle_tolerance
        self.position_tolerance = position_tolerance
        self.approach_height = approach_height

    def __call__(self, state: ToolState, hole: HolePose) -> tuple[int, np.ndarray]:
        params = np.zeros(9, dtype=np.float32)
        rot_err = self._orientation_error(state, hole)
        if np.linalg.norm(rot_err) > self.angle_tolerance:
            params[4:7] = _step_towards(rot_err, self.config.rotation_limit) / self.config.rotation_limit
            params[7] = F_LIM_MAX
            return int(PrimitiveType.ROTATION), params
        above = hole.position + np.array([0.0, 0.0, self.approach_height])
        pos_err = above - state.position
        if state.position[2] > hole.position[2] and np.linalg.norm(pos_err) > self.position_tolerance:
            params[0:3] = _step_towards(pos_err, self.config.translation_limit) / self.config.translation_limit
            params[3] = F_LIM_MAX
            return int(PrimitiveType.TRANSLATION), params
        params[8] = F_LIM_MAX
        return int(PrimitiveType.INSERTION), params

    def _orientation_error(self, state: ToolState, hole: HolePose) -> np.ndarray:
        """Rotation vector (world frame, rad) from the peg's orientation to the nearest aligned one."""
        if self.shape.symmetry == 0.0:
            target_yaw = quat_to_euler_zyx(state.quaternion)[2]
        else:
            yaw = quat_to_euler_zyx(state.quaternion)[2]
            sym = self.shape.symmetry
            target_yaw = hole.yaw + sym * round((yaw - hole.yaw) / sym)
        return quat_to_rotvec(quat_mul(yaw_quat(target_yaw), quat_conj(state.quaternion)))
