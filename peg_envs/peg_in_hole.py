"""The simulated peg-in-hole env, driven by the paper's insertion primitives."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from peg_envs.controller import PrimitiveController, PrimitiveResult
from peg_envs.geometry import SHAPES, PegShape
from peg_envs.primitives import (
    ACTION_PARAMETER_SIZES,
    Primitive,
    PrimitiveConfig,
    hybrid_action_space,
    make_primitive,
    validate_action,
)
from peg_envs.task import HolePose, PegTask, StepOutcome, check_number, check_vector

ROUND_HOLE_SIZE = 25.36e-3  # m, the paper's round hole
ROUND_CLEARANCE = 0.1e-3  # m: below this the contact compliance (about 0.1 mm) dominates, see docs/peg_envs.md


class PegInHoleEnv(gym.Env):
    """Insert a peg into a hole whose pose is known only up to noise, with the paper's insertion primitives.

    A peg hangs from a simulated robot (:class:`~peg_envs.robots.mujoco_robot.MujocoRobot`: a Cartesian
    impedance and a wrist F/T sensor). Each ``step`` runs one primitive to its exit through
    :class:`~peg_envs.controller.PrimitiveController`, the same code that drives a real robot.

    **Action space** ``Tuple(Discrete(3), Box(9))``: ``(k, x)`` with ``k`` = 0 translation, 1 rotation,
    2 insertion, and ``x`` (float32, shape (9,)) the parameters of *all* three primitives concatenated; the
    env reads only the slice of ``k``. :attr:`action_parameter_sizes` = (4, 4, 1) declares the layout.

    ======  ===========  =======================================================  ===================
    x       primitive    meaning                                                  bounds
    ======  ===========  =======================================================  ===================
    0:3     translation  velocity (vx, vy, vz) in units of ``v_max`` (0.5 cm/s)   [-1, 1], norm capped at 1
    3       translation  f_lim (N)                                                [0, 5]
    4:7     rotation     angular velocity (roll, pitch, yaw) in units of ``w_max``  [-1, 1], norm capped at 1
    7       rotation     f_lim (N), on the torque about the axis over 25 mm        [0, 5]
    8       insertion    f_lim (N); velocity (0, 0, -v_max)                       [0, 5]
    ======  ===========  =======================================================  ===================

    Bad input: a ``k`` outside {0, 1, 2}, parameters of the wrong shape, or NaN / infinite parameters raise
    ``ValueError``; finite parameters outside the Box are clipped to it (the convention for continuous
    actions). A primitive exits on force (``|<v_d, F_ext>| / |v_d| > f_lim``), on travel (25 mm, 4 deg),
    on a time-out, or on a safety stop (force over ``safety_force``, leaving the workspace).

    **Observation** ``Box(18)``, float32, in the *nominal* hole frame: tip position (cm), orientation as a
    rotation vector (deg), linear (cm/s) and angular (deg/s) velocity, external force (N) and torque about
    the tip (N cm); see :mod:`peg_envs.task`.

    **Reward** ``10 ** (3 - d)``, ``d`` the distance in cm from the tip to the goal (the true hole's axis at
    its bottom): about 1e-4 at reset, 1000 at the goal; 0 on the step the simulation goes unstable. On the
    successful step it is multiplied by ``1 +`` the primitives left in the budget (``success_reward_to_go``):
    the episode ends there, and without that credit hovering short of the goal would pay more than inserting.

    **Termination** on success (the tip within ``success_tolerance`` of the hole bottom and within
    ``success_radius`` of its axis), on a safety stop, or when the simulation goes unstable (NaN state,
    deep penetration; ``info["unstable"]``). **Truncation** after ``max_primitives`` primitives.

    **Info**: ``is_success``, ``exit_reason`` (force / travel / timeout / safety / fault / no_motion),
    ``primitive`` (its name), ``travel`` (m, or rad for a rotation), ``duration`` (s of robot time),
    ``true_hole_pose`` (x, y, z in m, yaw in rad), ``unstable``, ``safety_stop``, ``detail``,
    ``n_primitives``.

    **Reset**: the true hole is the nominal plus N(0, (2 mm, 2 mm, 0.5 deg)) on x, y, yaw; the tip starts
    30 mm above the nominal hole, x and y uniform in [-30, 30] mm, yaw uniform in [-10, 10] deg.

    :param shape: "square", "triangle", "pentagon", "round", or a :class:`~peg_envs.geometry.PegShape`
    :param hole_size: edge length (polygon) or diameter (round) of the hole (m); ``None``: the paper's size
    :param clearance: hole size minus peg size (m); ``None``: the paper's (round: 0.1 mm, see the docs)
    :param max_primitives: primitives per episode before truncation (the paper's H is 10 or 20)
    :param hole_position: nominal position of the hole's top-surface centre (m)
    :param hole_yaw: nominal yaw of the hole (rad)
    :param hole_depth: depth of the hole, also the goal depth (m)
    :param peg_length: length of the peg (m)
    :param hole_noise_std: std of the true hole pose about the nominal on x, y, yaw (m, m, rad)
    :param start_height: tip height above the nominal hole at reset (m)
    :param start_xy_range: half-width of the uniform reset range of x and y (m)
    :param start_yaw_range: half-width of the uniform reset range of yaw (rad)
    :param success_tolerance: success height tolerance above the hole bottom (m)
    :param success_radius: success distance tolerance from the hole axis (m)
    :param success_reward_to_go: on success, the last reward counts the goal reward for every primitive left
        (see :class:`~peg_envs.task.PegTask`); ``False`` gives the paper's reward alone
    :param v_max: translation speed at parameter norm 1 (m/s)
    :param w_max: rotation speed at parameter norm 1 (rad/s)
    :param translation_limit: travel limit of translation and insertion (m)
    :param rotation_limit: travel limit of rotation (rad)
    :param primitive_timeout: time-out of each primitive (s of robot time)
    :param rotation_lever_arm: lever arm that turns the rotation's torque into a force for f_lim (m)
    :param safety_force: external force that stops any primitive and ends the episode (N)
    :param safety_torque: external torque that stops any primitive and ends the episode (N m)
    :param workspace_half_width: half-width in x and y of the workspace around the nominal hole (m)
    :param max_tilt: tilt from vertical that triggers a safety stop (rad)
    :param robot_kwargs: further keywords of :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` (timestep,
        control_period, stiffness, friction, solref, force_noise, filter_cutoff, ...)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames (px)
    :param height: height of rendered frames (px)
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}
    #: Box entries owned by each discrete action, in order (the hybrid layout sb3_hybrid reads)
    action_parameter_sizes: tuple[int, ...] = ACTION_PARAMETER_SIZES

    def __init__(
        self,
        shape: str | PegShape = "square",
        *,
        hole_size: float | None = None,
        clearance: float | None = None,
        max_primitives: int = 20,
        hole_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        hole_yaw: float = 0.0,
        hole_depth: float = 0.02,
        peg_length: float = 0.05,
        hole_noise_std: tuple[float, float, float] = (0.002, 0.002, math.radians(0.5)),
        start_height: float = 0.03,
        start_xy_range: float = 0.03,
        start_yaw_range: float = math.radians(10.0),
        success_tolerance: float = 0.002,
        success_radius: float = 0.003,
        success_reward_to_go: bool = True,
        v_max: float = 0.005,
        w_max: float = 0.1,
        translation_limit: float = 0.025,
        rotation_limit: float = math.radians(4.0),
        primitive_timeout: float = 10.0,
        rotation_lever_arm: float = 0.025,
        safety_force: float = 30.0,
        safety_torque: float = 3.0,
        workspace_half_width: float = 0.06,
        max_tilt: float = math.radians(20.0),
        robot_kwargs: dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if max_primitives < 1:
            raise ValueError(f"max_primitives must be at least 1, got {max_primitives}")
        # A NaN or negative physical constant must fail here, naming itself, not as a strange episode later.
        check_vector("hole_position", hole_position, 3)
        check_number("hole_yaw", hole_yaw)
        for name, value in (("hole_depth", hole_depth), ("peg_length", peg_length), ("v_max", v_max), ("w_max", w_max),
                            ("translation_limit", translation_limit), ("rotation_limit", rotation_limit),
                            ("primitive_timeout", primitive_timeout), ("rotation_lever_arm", rotation_lever_arm),
                            ("safety_force", safety_force), ("safety_torque", safety_torque)):
            check_number(name, value, low=0.0, low_open=True)
        self.peg_shape = _resolve_shape(shape, hole_size, clearance)
        self.max_primitives = max_primitives
        self._max_steps = max_primitives  # steps before truncation; an env with finer steps sets its own
        self.render_mode = render_mode
        self.width, self.height = width, height
        self.nominal_hole = HolePose(np.asarray(hole_position, dtype=np.float64), float(hole_yaw))
        noise_x, noise_y, noise_yaw = (float(v) for v in hole_noise_std)
        self.task = PegTask(
            hole_noise_std=(noise_x, noise_y, noise_yaw), start_height=start_height, start_xy_range=start_xy_range,
            start_yaw_range=start_yaw_range, goal_depth=hole_depth, success_tolerance=success_tolerance,
            success_radius=success_radius, success_reward_to_go=success_reward_to_go,
            workspace_half_width=workspace_half_width, max_tilt=max_tilt,
        )
        self.primitive_config = PrimitiveConfig(
            v_max=v_max, w_max=w_max, translation_limit=translation_limit, rotation_limit=rotation_limit,
            timeout=primitive_timeout, rotation_lever_arm=rotation_lever_arm,
        )
        from peg_envs.robots.mujoco_robot import MujocoRobot  # mujoco is imported only when an env is built

        self.robot = MujocoRobot(self.peg_shape, hole_depth=hole_depth, peg_length=peg_length, **(robot_kwargs or {}))
        self.controller = PrimitiveController(self.robot, self.task.workspace(self.nominal_hole), safety_force,
                                              safety_torque)
        self.observation_space = self.task.observation_space()
        self.action_space = hybrid_action_space()
        self.true_hole = self.nominal_hole
        self._n_primitives = 0
        self._needs_reset = True
        self._renderer = None
        self._viewer = None

    # --- Gymnasium API -----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        start = self.task.sample_episode(self.np_random, self.nominal_hole)
        self.true_hole = start.hole
        self.robot.set_hole_pose(self.true_hole.position, self.true_hole.yaw)
        self.robot.seed(start.noise_seed)
        self.robot.move_to(start.position, start.quaternion)
        self.robot.tare()
        state = self.robot.read_state()
        self._n_primitives = 0
        self._needs_reset = False
        info = self._info(StepOutcome(), None, "none")
        if self.render_mode == "human":
            self.render()
        return self.task.observation(state, self.nominal_hole), info

    def step(self, action):
        """Run one primitive: a hybrid action ``(k, x)``, or a ready-made :class:`~peg_envs.primitives.Primitive`
        (how :class:`peg_envs.wrappers.DiscretePrimitives` passes parameters the Box excludes, e.g. f_lim = inf)."""
        self._check_running()
        if isinstance(action, Primitive):
            primitive = action
        else:
            k, params = validate_action(action)
            primitive = make_primitive(k, params, self.primitive_config)
        return self._conclude_step(self.controller.run(primitive), primitive.kind.name.lower())

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        import mujoco

        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.robot.model, self.height, self.width)
            self._renderer.update_scene(self.robot.data, camera="side")
            return self._renderer.render()
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.robot.model, self.robot.data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.robot.close()

    # --- helpers -----------------------------------------------------------------------------------------------
    def _check_running(self) -> None:
        if self._needs_reset:
            raise RuntimeError("call reset() before step(): the episode has ended")

    def _conclude_step(self, result: PrimitiveResult, primitive_name: str):
        """Count the step; observation, reward, termination and info after ``result`` (every action interface)."""
        self._n_primitives += 1
        outcome = self.task.outcome(result, self.true_hole, steps_left=self._max_steps - self._n_primitives)
        truncated = not outcome.terminated and self._n_primitives >= self._max_steps
        self._needs_reset = outcome.terminated or truncated
        info = self._info(outcome, result, primitive_name)
        if self.render_mode == "human":
            self.render()
        return self.task.observation(result.state, self.nominal_hole), outcome.reward, outcome.terminated, truncated, info

    def _info(self, outcome: StepOutcome, result: PrimitiveResult | None, primitive: str) -> dict[str, Any]:
        # In simulation a robot fault is the physics going unstable.
        return {
            **outcome.info(result, primitive, self._n_primitives),
            "true_hole_pose": self.true_hole.as_array(),
            "unstable": outcome.fault,
        }


def _resolve_shape(shape: str | PegShape, hole_size: float | None, clearance: float | None) -> PegShape:
    if isinstance(shape, PegShape):
        base = shape
    elif shape == "round":
        base = PegShape("round", 0, ROUND_HOLE_SIZE, ROUND_CLEARANCE)
    elif shape in SHAPES:
        base = SHAPES[shape]
    else:
        raise ValueError(f"unknown shape {shape!r}; choose from {[*SHAPES, 'round']} or pass a PegShape")
    return PegShape(base.name, base.sides, hole_size if hole_size is not None else base.hole_size,
                    clearance if clearance is not None else base.clearance)
