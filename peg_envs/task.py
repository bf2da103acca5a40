"""The peg-in-hole task, shared by the simulated and the real-robot env: reset poses, observation, reward
and success, computed from a :class:`~peg_envs.robots.base.ToolState` and hole poses.

A hole pose is its top-surface centre (m, base frame) and its yaw about the vertical (rad); holes are level.
The *nominal* hole pose is what the agent is told; the *true* pose (nominal plus noise) is where the hole
is, and only reward and success use it.

The observation (float32, shape (18,)) is the tool state in the nominal hole frame, entry by entry as
:data:`OBSERVATION_LAYOUT` declares it (:func:`observation_table` writes it out, in the env docstrings).
Centimetres and degrees keep every entry of order 1 to 10 at the scale of the task; the clip bounds lie
beyond the workspace and the safety limits, so they only cut transient spikes (a saturating sensor).

Reward ``10 ** (3 - d)`` with ``d`` the distance (cm) from the tip to the goal, the true hole's axis at
``goal_depth`` below its top surface. In cm the reward spans about 1e-4 at the reset distance to 1000
at the goal; in mm it underflows to 0 almost everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from peg_envs.config import TaskConfig, document
from peg_envs.controller import PrimitiveResult, Workspace
from peg_envs.robots.base import ToolState
from peg_envs.rotations import quat_mul, quat_rotate, quat_rotate_rows, quat_to_rotvec, yaw_quat

#: the observation, three entries (x, y, z) per row: quantity, unit, the factor from SI to that unit, clip bound
OBSERVATION_LAYOUT: tuple[tuple[str, str, float, float], ...] = (
    ("tip position relative to the nominal hole", "cm", 100.0, 10.0),
    ("peg orientation relative to the nominal hole, as a rotation vector", "deg", 180.0 / math.pi, 180.0),
    ("tip linear velocity", "cm/s", 100.0, 10.0),
    ("angular velocity", "deg/s", 180.0 / math.pi, 180.0),
    ("external force on the peg", "N", 1.0, 50.0),
    ("external torque on the peg about the tip", "N cm", 100.0, 500.0),
)
_OBS_BOUND = np.array([bound for *_, bound in OBSERVATION_LAYOUT for _ in "xyz"], dtype=np.float32)
_OBS_BOUND_64 = _OBS_BOUND.astype(np.float64)
_OBS_SCALE = np.array([scale for _, _, scale, _ in OBSERVATION_LAYOUT for _ in "xyz"])


def observation_table() -> list[str]:
    """The rows of :data:`OBSERVATION_LAYOUT` as an reST list-table, one row per entry."""
    lines = [".. list-table::", "   :header-rows: 1", "", "   * - Num", "     - Observation", "     - Min", "     - Max",
             "     - Unit"]
    for row, (quantity, unit, _, bound) in enumerate(OBSERVATION_LAYOUT):
        for i, axis in enumerate("xyz"):
            lines += [f"   * - {3 * row + i}", f"     - {quantity}, {axis}", f"     - {-bound:g}", f"     - {bound:g}",
                      f"     - {unit}"]
    return lines


@dataclass(frozen=True)
class HolePose:
    """Top-surface centre ``position`` (m, shape (3,)) and ``yaw`` (rad) of a level hole."""

    position: np.ndarray
    yaw: float = 0.0

    def as_array(self) -> np.ndarray:
        """(x, y, z, yaw) in m and rad."""
        return np.array([*self.position, self.yaw])


@dataclass(frozen=True)
class EpisodeStart:
    """What one reset draws from its seed, in the one order every env uses (same seed, same episode).

    :param hole: the true hole pose (the sim puts its hole there; a real cell's hole is where it is, and a
        digital twin places its simulated hole there)
    :param noise_seed: the seed of the robot's sensor noise
    :param position: start position of the tool (m)
    :param quaternion: start orientation of the tool ``(w, x, y, z)``
    """

    hole: HolePose
    noise_seed: int
    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class StepOutcome:
    """What the end of one primitive means for the episode, the same in the simulated and the real env.

    :param success: the peg is inserted
    :param reward: the task reward (0 after a fault)
    :param fault: the robot faulted (in simulation: the physics went unstable)
    :param safety: the controller stopped on a safety limit
    """

    success: bool = False
    reward: float = 0.0
    fault: bool = False
    safety: bool = False

    @property
    def terminated(self) -> bool:
        """Success, a fault and a safety stop all end the episode."""
        return self.success or self.fault or self.safety

    def info(self, result: PrimitiveResult | None, primitive: str, n_primitives: int) -> dict[str, Any]:
        """The ``info`` entries both envs give; ``result`` is ``None`` at reset."""
        return {
            "is_success": bool(self.success),
            "exit_reason": "reset" if result is None else result.exit_reason,
            "primitive": primitive,
            "travel": 0.0 if result is None else float(result.travel),
            "duration": 0.0 if result is None else float(result.duration),
            "safety_stop": self.safety,
            "detail": "" if result is None else result.detail,
            "n_primitives": n_primitives,
        }


@document
@dataclass(frozen=True)
class PegTask(TaskConfig):
    """The task: reset draw, observation, reward and success, from the constants of
    :class:`~peg_envs.config.TaskConfig` (the paper's simulation setup by default)."""

    # --- spaces and observation ------------------------------------------------------------------------------
    @staticmethod
    def observation_space() -> spaces.Box:
        return spaces.Box(-_OBS_BOUND, _OBS_BOUND, dtype=np.float32)

    @staticmethod
    def observation(state: ToolState, nominal: HolePose) -> np.ndarray:
        """The agent's observation: the tool state in the nominal hole frame (:data:`OBSERVATION_LAYOUT`)."""
        inv = yaw_quat(-nominal.yaw)
        values = state.floats()
        # position relative to the hole, linear and angular velocity, force, torque: one (5, 3) array, one rotation
        rows = np.array((*values[0:3], *values[7:19])).reshape(5, 3)
        rows[0] -= nominal.position
        rotated = quat_rotate_rows(inv, rows)
        obs = np.empty(18)
        obs[0:3] = rotated[0]
        obs[3:6] = quat_to_rotvec(quat_mul(inv.tolist(), values[3:7]))  # in floats: numpy scalars cost more than the product
        obs[6:18] = rotated[1:].reshape(12)
        obs *= _OBS_SCALE  # the units of OBSERVATION_LAYOUT (x * 180 / pi is what np.degrees computes)
        np.maximum(obs, -_OBS_BOUND_64, out=obs)  # np.clip's work, without its Python wrapper
        np.minimum(obs, _OBS_BOUND_64, out=obs)
        obs[np.isnan(obs)] = 0.0  # a NaN reading reads as 0; infinities are clipped to the bound above
        return obs.astype(np.float32)

    # --- reset ---------------------------------------------------------------------------------------------------
    def sample_hole_pose(self, rng: np.random.Generator, nominal: HolePose) -> HolePose:
        """True hole pose: the nominal plus Gaussian noise on x, y and yaw."""
        sx, sy, syaw = self.hole_noise_std
        noise = rng.normal(0.0, 1.0, 3) * (sx, sy, syaw)
        offset = quat_rotate(yaw_quat(nominal.yaw), np.array([noise[0], noise[1], 0.0]))
        return HolePose(nominal.position + offset, nominal.yaw + float(noise[2]))

    def sample_start_pose(self, rng: np.random.Generator, nominal: HolePose) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose (position m, quaternion) at reset, relative to the nominal hole."""
        xy = rng.uniform(-self.start_xy_range, self.start_xy_range, 2)
        yaw = rng.uniform(-self.start_yaw_range, self.start_yaw_range)
        rel = np.array([xy[0], xy[1], self.start_height])
        return nominal.position + quat_rotate(yaw_quat(nominal.yaw), rel), yaw_quat(nominal.yaw + yaw)

    def sample_episode(self, rng: np.random.Generator, nominal: HolePose) -> EpisodeStart:
        """True hole pose, sensor-noise seed and start pose, drawn in this order."""
        hole = self.sample_hole_pose(rng, nominal)
        noise_seed = int(rng.integers(2**32))
        position, quaternion = self.sample_start_pose(rng, nominal)
        return EpisodeStart(hole, noise_seed, position, quaternion)

    def workspace(self, nominal: HolePose) -> Workspace:
        """The box around the nominal hole the tool must stay in, and the largest tilt."""
        h = self.workspace_half_width
        low = nominal.position + np.array([-h, -h, -self.workspace_depth])
        high = nominal.position + np.array([h, h, self.workspace_height])
        return Workspace(low, high, self.max_tilt)

    # --- reward and success ------------------------------------------------------------------------------------
    def goal_position(self, hole: HolePose) -> np.ndarray:
        return hole.position - np.array([0.0, 0.0, self.goal_depth])

    def distance(self, state: ToolState, hole: HolePose) -> float:
        """Distance from the tip to the goal, in ``reward_unit``."""
        return float(np.linalg.norm(state.position - self.goal_position(hole))) / self.reward_unit

    def reward(self, state: ToolState, hole: HolePose) -> float:
        return float(10.0 ** (3.0 - self.distance(state, hole)))

    def outcome(
        self,
        result: PrimitiveResult,
        hole: HolePose,
        is_success: Callable[[ToolState], bool] | None = None,
        steps_left: int = 0,
    ) -> StepOutcome:
        """Success, reward and the reasons to end the episode after ``result``.

        :param result: how the primitive ended
        :param hole: the hole reward (and, without ``is_success``, success) is measured against
        :param is_success: a success test replacing :meth:`is_success` (a real cell's own test)
        :param steps_left: steps left in the episode's budget after this one (see ``success_reward_to_go``)
        """
        fault = result.exit_reason == "fault"
        if fault:
            return StepOutcome(fault=True)
        success = is_success(result.state) if is_success is not None else self.is_success(result.state, hole)
        reward = self.reward(result.state, hole)
        if success and self.success_reward_to_go:
            g = self.reward_to_go_discount
            reward *= 1 + steps_left if g == 1.0 else (1.0 - g ** (steps_left + 1)) / (1.0 - g)
        return StepOutcome(success, reward, safety=result.exit_reason == "safety")

    def is_success(self, state: ToolState, hole: HolePose) -> bool:
        """The tip is within ``success_tolerance`` of the goal depth and ``success_radius`` of the hole axis."""
        d = state.position - hole.position
        depth = -float(d[2])
        return depth >= self.goal_depth - self.success_tolerance and math.hypot(d[0], d[1]) <= self.success_radius
