"""The peg-in-hole task, shared by the simulated and the real-robot env: reset poses, observation, reward
and success, computed from a :class:`~peg_envs.robots.base.ToolState` and hole poses.

A hole pose is its top-surface centre (m, base frame) and its yaw about the vertical (rad); holes are level.
The *nominal* hole pose is what the agent is told; the *true* pose (nominal plus noise) is where the hole
is, and only reward and success use it.

Observation (float32, shape (18,)), in the nominal hole frame:

=====  ======================================================  ======  ==============
index  quantity                                                unit    clipped to
=====  ======================================================  ======  ==============
0:3    tip position relative to the nominal hole                cm      +-10
3:6    peg orientation relative to the nominal hole, rotvec    deg     +-180
6:9    tip linear velocity                                      cm/s    +-10
9:12   angular velocity                                         deg/s   +-180
12:15  external force on the peg                                N       +-50
15:18  external torque on the peg about the tip                 N cm    +-500
=====  ======================================================  ======  ==============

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

from peg_envs.checks import check_number, check_vector
from peg_envs.controller import MAX_TILT, SAFETY_FORCE, SAFETY_TORQUE, PrimitiveResult, Workspace
from peg_envs.geometry import HOLE_DEPTH
from peg_envs.robots.base import ToolState
from peg_envs.rotations import quat_mul, quat_rotate, quat_rotate_rows, quat_to_rotvec, yaw_quat

_OBS_BOUND = np.array([10.0] * 3 + [180.0] * 3 + [10.0] * 3 + [180.0] * 3 + [50.0] * 3 + [500.0] * 3, dtype=np.float32)
_OBS_BOUND_64 = _OBS_BOUND.astype(np.float64)
# what each observation entry's SI value is multiplied by: cm, degrees, cm/s, degrees/s, N, N cm
_OBS_SCALE = np.array([100.0] * 3 + [180.0 / math.pi] * 3 + [100.0] * 3 + [180.0 / math.pi] * 3 + [1.0] * 3 + [100.0] * 3)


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


@dataclass(frozen=True)
class PegTask:
    """Constants of the task (the paper's simulation setup by default).

    :param hole_noise_std: standard deviation of the true hole pose about the nominal on (x, y, yaw) (m, m, rad)
    :param start_height: height of the tip above the nominal hole's top surface at reset (m)
    :param start_xy_range: half-width of the uniform reset range of the tip's x and y (m)
    :param start_yaw_range: half-width of the uniform reset range of the peg's yaw (rad)
    :param goal_depth: depth of the goal below the top surface, i.e. the hole's bottom (m)
    :param success_tolerance: success when the tip is within this height of the goal depth (m)
    :param success_radius: ... and within this distance of the hole axis (m)
    :param reward_unit: length unit of the reward distance (m); 0.01 = cm
    :param workspace_half_width: half-width of the workspace box around the nominal hole, x and y (m)
    :param workspace_height: top of the workspace above the nominal top surface (m)
    :param workspace_depth: bottom of the workspace below the nominal top surface (m)
    :param max_tilt: largest tilt of the peg from vertical before a safety stop (rad)
    :param safety_force: external force that stops any primitive and ends the episode (N), far above any f_lim
    :param safety_torque: external torque that stops any primitive and ends the episode (N m)
    :param success_reward_to_go: on success the episode ends, and its last reward counts the goal reward once
        for every primitive left in the budget, as if the peg stayed at the goal until truncation; ``False``: the
        paper's reward alone. Why (without it, hovering short of the bottom out-earns inserting, and a measured
        run learned that): docs/peg_envs.md, "Reward, success, episode end", the one place it is explained.
    :param reward_to_go_discount: discount per step left of that reward to go (dimensionless, in (0, 1]): the
        last reward is the goal reward times ``sum(discount ** i for i in range(steps_left + 1))``; 1 (default)
        counts every step left once. Set to the learner's gamma, it pays exactly the discounted value of staying
        at the goal: with 0.3 s velocity steps, 1 makes one success worth up to 3e5, which we read as swamping
        SAC's critic (docs/peg_envs.md, "Baselines")
    """

    hole_noise_std: tuple[float, float, float] = (0.002, 0.002, math.radians(0.5))
    start_height: float = 0.03
    start_xy_range: float = 0.03
    start_yaw_range: float = math.radians(10.0)
    goal_depth: float = HOLE_DEPTH
    success_tolerance: float = 0.002
    success_radius: float = 0.003
    reward_unit: float = 0.01
    workspace_half_width: float = 0.06
    workspace_height: float = 0.06
    workspace_depth: float = 0.04
    max_tilt: float = MAX_TILT
    safety_force: float = SAFETY_FORCE
    safety_torque: float = SAFETY_TORQUE
    success_reward_to_go: bool = True
    reward_to_go_discount: float = 1.0

    def __post_init__(self) -> None:
        check_vector("hole_noise_std", self.hole_noise_std, 3, low=0.0)
        # start_height may be negative: a start inside the hole (the tests start there to probe its walls)
        check_number("start_height", self.start_height)
        for name in ("goal_depth", "reward_unit", "workspace_half_width", "workspace_height", "workspace_depth",
                     "safety_force", "safety_torque"):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        for name in ("start_xy_range", "start_yaw_range", "success_tolerance", "success_radius"):
            check_number(name, getattr(self, name), low=0.0)
        check_number("max_tilt", self.max_tilt, low=0.0, high=math.pi, low_open=True)
        check_number("reward_to_go_discount", self.reward_to_go_discount, low=0.0, high=1.0, low_open=True)

    # --- spaces and observation ------------------------------------------------------------------------------
    @staticmethod
    def observation_space() -> spaces.Box:
        return spaces.Box(-_OBS_BOUND, _OBS_BOUND, dtype=np.float32)

    @staticmethod
    def observation(state: ToolState, nominal: HolePose) -> np.ndarray:
        """The agent's observation: the tool state in the nominal hole frame (see the module table)."""
        inv = yaw_quat(-nominal.yaw)
        values = state.floats()
        # position relative to the hole, linear and angular velocity, force, torque: one (5, 3) array, one rotation
        rows = np.array((*values[0:3], *values[7:19])).reshape(5, 3)
        rows[0] -= nominal.position
        rotated = quat_rotate_rows(inv, rows)
        obs = np.empty(18)
        obs[0:3] = rotated[0]
        obs[3:6] = quat_to_rotvec(quat_mul(inv.tolist(), values[3:7]))  # the product in floats: numpy's scalars cost 2 us
        obs[6:18] = rotated[1:].reshape(12)
        obs *= _OBS_SCALE  # the units of the module table (x * 180 / pi is what np.degrees computes)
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
