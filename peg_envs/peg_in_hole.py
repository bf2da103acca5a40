"""The simulated peg-in-hole envs: :class:`PegSimEnv`, the simulated cell under any action interface, and
:class:`PegInHoleEnv`, the paper's env driven by its insertion primitives (ids ``Peg<Task>-v0``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from peg_envs.actions import PrimitiveActions
from peg_envs.config import (
    SIM_SETTINGS,
    EpisodeConfig,
    EthernetConfig,
    PrimitiveConfig,
    RenderConfig,
    SceneConfig,
    TaskConfig,
    WaterproofConfig,
    document_settings,
    fill_marker,
    read_settings,
)
from peg_envs.controller import PrimitiveResult
from peg_envs.env_base import PegEnvBase
from peg_envs.geometry import ROUND_CLEARANCE, ROUND_HOLE_SIZE, PegShape, resolve_shape
from peg_envs.robots.base import Robot, ToolState
from peg_envs.robots.mujoco_robot import CONTROL_PERIOD, MujocoRobot, make_sim_robot
from peg_envs.task import EpisodeStart, PegTask, StepOutcome, observation_table

__all__ = ["RENDER_EVERY", "ROUND_CLEARANCE", "ROUND_HOLE_SIZE", "PegInHoleEnv", "PegSimEnv"]

#: default ``render_every`` (control periods per frame)
RENDER_EVERY = RenderConfig.render_every


class PegSimEnv(PegEnvBase):
    """The simulated cell: a :class:`~peg_envs.robots.mujoco_robot.MujocoRobot` from
    :func:`~peg_envs.robots.mujoco_robot.make_sim_robot`, a true hole pose drawn about the nominal one at every
    reset, and rendering. An action interface of :mod:`peg_envs.actions` completes it: :class:`PegInHoleEnv`
    (primitives) and :class:`~peg_envs.velocity.PegVelocityEnv` (velocity control).

    Its keywords are the settings of :data:`peg_envs.config.SIM_SETTINGS`, listed with units and defaults under
    **Arguments** in :class:`PegInHoleEnv`.
    """

    metadata = {
        "render_modes": ["rgb_array", "rgb_array_list", "human"],
        # the defaults' rate; each env sets its own from render_every and its robot's control period
        "render_fps": 1.0 / (RENDER_EVERY * CONTROL_PERIOD),
    }
    robot: MujocoRobot
    #: whether a step is one primitive, whose frames ``frame_per_step`` can hand out one per step (set by the
    #: action interface)
    _frames_per_primitive: bool

    def __init__(self, shape: str | PegShape | WaterproofConfig | EthernetConfig = SceneConfig.shape, **settings: Any) -> None:
        given = read_settings(SIM_SETTINGS, {"shape": shape, **settings}, type(self).__name__)
        scene = SceneConfig(**given.get(SceneConfig, {}))
        render = RenderConfig(**given.get(RenderConfig, {}))
        if render.frame_per_step and render.render_mode != "rgb_array":
            raise ValueError(f"frame_per_step needs render_mode='rgb_array', got {render.render_mode!r}")
        if render.frame_per_step and not self._frames_per_primitive:
            raise ValueError(f"frame_per_step is not supported by {type(self).__name__}, whose steps are not primitives "
                             "(render_every = its control_periods gives one frame per step)")
        task_settings = given.get(TaskConfig, {})
        if "hole_noise_std" in task_settings:
            task_settings["hole_noise_std"] = tuple(float(v) for v in task_settings["hole_noise_std"])
        task = PegTask(goal_depth=scene.hole_depth, **task_settings)
        primitive_config = PrimitiveConfig(**given.get(PrimitiveConfig, {}))
        self.peg_shape = resolve_shape(scene.shape, scene.hole_size, scene.clearance)
        #: the keywords the robot was built with besides the shape (a domain randomisation rebuilds it from them)
        self.robot_kwargs = {"hole_depth": scene.hole_depth, "peg_length": scene.peg_length, **(scene.robot_kwargs or {})}
        super().__init__(
            lambda: make_sim_robot(self.peg_shape, **self.robot_kwargs),
            task=task, primitive_config=primitive_config, episode=EpisodeConfig(**given.get(EpisodeConfig, {})),
        )
        self.render_mode = render.render_mode
        self.width, self.height = render.width, render.height
        self.render_every = render.render_every
        self.frame_per_step = render.frame_per_step
        # an instance attribute: the frame rate follows this env's render_every and control period
        self.metadata = {**self.metadata, "render_fps": 1.0 / (self.render_every * self.robot.control_period)}
        # frames are taken during primitives only when a render mode uses them; the tap passes every call on
        self._tapped = self.render_mode in ("rgb_array_list", "human") or self.frame_per_step
        if self._tapped:
            self.controller.robot = _FrameTap(self.robot, self._take_due_frames)
        self.true_hole = self.nominal_hole
        self._renderer: Any = None
        self._viewer: Any = None
        self._frames: list[np.ndarray] = []  # taken and not yet handed out
        self._next_frame = 0  # control period (counted on the robot clock) at which the next frame is due
        self._shown: np.ndarray | None = None  # frame_per_step: the frame of the current step
        self._last_obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._held_result: tuple | None = None  # frame_per_step: the primitive's step, returned with its last frame

    # --- Gymnasium API -----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self._frames, self._shown, self._held_result, self._last_obs = [], None, None, obs
        if self._tapped:
            self._next_frame = self._period_now()
            self._take_due_frames()  # the frame of the start
            if self.frame_per_step:
                self._shown = self._frames.pop()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        """Run ``action`` (see the action space). With ``frame_per_step``, a step that replays a frame of the last
        primitive ignores ``action`` (see :class:`PegInHoleEnv`, **Rendering**)."""
        if self._held_result is not None:
            return self._replay_step()
        result = super().step(action)
        if self.render_mode == "human":
            self.render()
        if not self.frame_per_step:
            return result
        self._held_result, self._shown = result, None
        return self._replay_step()

    def render(self):
        """``"rgb_array"``: a frame (height, width, 3) of the current state, or with ``frame_per_step`` the
        frame of this step; ``"rgb_array_list"``: the frames taken since the last call (then forgotten);
        ``"human"``: syncs the viewer."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "rgb_array":
            return self._shown if self._shown is not None else self._draw()
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        self._sync_viewer()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.robot.close()

    def replace_robot(self, robot: MujocoRobot) -> None:
        """Drive ``robot`` from the next reset on (a robot of the same scene: :class:`~peg_envs.wrappers.DomainRandomization`
        builds one per episode); the old one is closed."""
        old, self.robot = self.robot, robot
        self.controller.robot = _FrameTap(robot, self._take_due_frames) if self._tapped else robot
        for name in ("_renderer", "_viewer"):  # they hold the old model
            if getattr(self, name) is not None:
                getattr(self, name).close()
                setattr(self, name, None)
        old.close()

    # --- the robot side of the base ----------------------------------------------------------------------------
    def _begin_episode(self, start: EpisodeStart) -> ToolState:
        # the true hole is where the draw puts it; only reward and success see it
        self.true_hole = start.hole
        self.robot.set_hole_pose(self.true_hole.position, self.true_hole.yaw)
        self.robot.seed(start.noise_seed)
        self.robot.move_to(start.position, start.quaternion)
        self.robot.tare()
        return self.robot.read_state()

    def _outcome(self, result: PrimitiveResult, steps_left: int) -> StepOutcome:
        return self.task.outcome(result, self.true_hole, steps_left=steps_left)

    def _extra_info(self, outcome: StepOutcome, state: ToolState) -> dict[str, Any]:
        # In simulation a robot fault is the physics going unstable.
        return {"true_hole_pose": self.true_hole.as_array(), "unstable": outcome.fault}

    # --- rendering ---------------------------------------------------------------------------------------------
    def _draw(self) -> np.ndarray:
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.robot.model, self.height, self.width)
        self._renderer.update_scene(self.robot.data, camera=self.robot.scene.camera)
        return self._renderer.render()

    def _sync_viewer(self) -> None:
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.robot.model, self.robot.data)
        self._viewer.sync()

    def _period_now(self) -> int:
        # whole control periods on the robot clock: rounding absorbs the float sum of the physics steps
        return round(self.robot.read_state().time / self.robot.control_period)

    def _take_due_frames(self) -> None:
        """Take the frames due by now on the robot clock (called after every robot call that advances it)."""
        now = self._period_now()
        if now < self._next_frame:
            return
        due = (now - self._next_frame) // self.render_every + 1
        self._next_frame += due * self.render_every
        if self.render_mode == "human":
            self._sync_viewer()
            return
        frame = self._draw()
        # several frames fall due at once only inside a stop's settling (one physics call): they show its end
        self._frames.extend([frame] * due)

    def _replay_step(self):
        """frame_per_step: show the next frame of the held primitive; its real step comes with the last one."""
        assert self._held_result is not None
        if self._frames:
            self._shown = self._frames.pop(0)
        elif self._shown is None:  # the primitive took no frame: show the state it left
            self._shown = self._draw()
        if self._frames:
            # a copy: users keep what a step returns (Gymnasium's checker warns about shared observations)
            return self._last_obs.copy(), 0.0, False, False, {"frame_replay": True, "is_success": False}
        result, self._held_result = self._held_result, None
        self._last_obs = result[0]
        return result



class PegInHoleEnv(PrimitiveActions, PegSimEnv):
    """Peg-in-hole insertion with the paper's three insertion primitives (ids ``Peg<Task>-v0``).

    .. rubric:: Description

    Insert a peg into a hole whose pose is known only up to noise, with the insertion primitives of Zhang et al.
    (ICRA 2022). The peg hangs from a simulated robot (:class:`~peg_envs.robots.mujoco_robot.MujocoRobot`: a
    Cartesian impedance and a wrist F/T sensor) in a scene of :mod:`peg_envs.scenes`. Each ``step`` runs one
    primitive to its exit through :class:`~peg_envs.controller.PrimitiveController`, the same code that drives a
    real robot (:class:`~peg_envs.real.PegRealEnv`). Tasks: ``PegSquare-v0``, ``PegTriangle-v0``,
    ``PegPentagon-v0``, ``PegSquareTight-v0`` (0.4 mm clearance) and ``PegRound-v0``, and the paper's real-robot
    tasks ``PegRoundTight-v0`` (0.05 mm clearance), ``PegWaterproof-v0`` and ``PegEthernet-v0`` (keyed connectors,
    :mod:`peg_envs.scenes.connector`).

    .. rubric:: Action Space

    ``Tuple(Discrete(3), Box(9))``: ``(k, x)`` with ``k`` = 0 translation, 1 rotation, 2 insertion, and ``x``
    (float32, shape (9,)) the parameters of *all* three primitives concatenated; the env reads only the slice of
    ``k``. :attr:`action_parameter_sizes` = (4, 4, 1) declares the layout.

    ======  ===========  ==========================================================  ==========================
    x       primitive    meaning                                                     bounds
    ======  ===========  ==========================================================  ==========================
    0:3     translation  velocity (vx, vy, vz) in units of ``v_max``                 [-1, 1], norm capped at 1
    3       translation  f_lim (N)                                                   [0, 5]
    4:7     rotation     angular velocity (roll, pitch, yaw) in units of ``w_max``   [-1, 1], norm capped at 1
    7       rotation     f_lim (N), on the torque about the axis over the lever arm  [0, 5]
    8       insertion    f_lim (N); velocity (0, 0, -``v_max``)                      [0, 5]
    ======  ===========  ==========================================================  ==========================

    ``step`` also takes a ready-made :class:`~peg_envs.primitives.Primitive` (what
    :class:`~peg_envs.wrappers.DiscretePrimitives` passes: its f_lim = inf lies outside the Box). Bad input: a
    ``k`` outside {0, 1, 2}, parameters of the wrong shape, or NaN / infinite parameters raise ``ValueError``;
    finite parameters outside the Box are clipped to it (the convention for continuous actions). A primitive
    exits on force (``|<v_d, F_ext>| / |v_d| > f_lim``), on travel (``translation_limit``, ``rotation_limit``), on
    ``primitive_timeout``, or on a safety stop (force over ``safety_force``, torque over ``safety_torque``, tilt
    over ``max_tilt``, leaving the workspace); see :mod:`peg_envs.controller` and :mod:`peg_envs.primitives`.

    .. rubric:: Observation Space

    ``Box(18)``, float32, the tool state in the *nominal* hole frame (:data:`peg_envs.task.OBSERVATION_LAYOUT`),
    clipped to bounds beyond the workspace and the safety limits (so only transient spikes are cut); a NaN reading
    reads as 0:

    .. observation-table::

    .. rubric:: Rewards

    ``10 ** (3 - d)``, ``d`` the distance in cm from the tip to the goal (the true hole's axis at its bottom):
    about 1e-4 at reset, 1000 at the goal; 0 on the step the simulation goes unstable. With
    ``success_reward_to_go`` the successful step's reward counts the goal reward once for every primitive left in
    the budget (discounted by ``reward_to_go_discount``).

    .. rubric:: Starting State

    The true hole is the nominal one (``hole_position``, ``hole_yaw``) plus Gaussian noise of standard deviation
    ``hole_noise_std`` on x, y and yaw; the tip starts ``start_height`` above the nominal hole, x and y uniform
    within ``start_xy_range``, yaw uniform within ``start_yaw_range``; the F/T sensor is tared there. One seed
    gives one episode, in simulation and on a real cell alike.

    .. rubric:: Episode End

    **Termination** on success (the tip within ``success_tolerance`` of the hole bottom and within
    ``success_radius`` of its axis), on a safety stop, or when the simulation goes unstable (NaN state, deep
    penetration; ``info["unstable"]``). **Truncation** after ``max_primitives`` primitives.

    **Info**: ``is_success``, ``exit_reason`` (force / travel / timeout / safety / fault / no_motion; ``reset``
    at reset), ``primitive`` (its name), ``travel`` (m, or rad for a rotation), ``duration`` (s of robot time),
    ``safety_stop``, ``detail``, ``n_primitives``, ``true_hole_pose`` (x, y, z in m, yaw in rad), ``unstable``.

    .. rubric:: Arguments

    Keywords of ``gym.make(id, ...)`` and of the constructor, declared once in :mod:`peg_envs.config`
    (:data:`~peg_envs.config.SIM_SETTINGS`); an unknown keyword raises ``TypeError``, a bad value ``ValueError``,
    each naming the keyword::

        env = gymnasium.make("PegSquare-v0", max_primitives=10, render_mode="rgb_array")

    .. settings-table::

    **Rendering** (camera ``"side"``; the renderer is created at the first frame). With ``"rgb_array_list"``,
    ``"human"``, or ``"rgb_array"`` plus ``frame_per_step``, a frame is taken at reset and then every
    ``render_every`` control periods of robot time, counted from the reset and including the settling after each
    stop (a stop settles in one physics call: frames due inside it show its end), so an episode of ``T`` robot
    seconds after the reset yields ``1 + floor(T / (render_every * control_period))`` frames. Gymnasium's
    ``RecordVideo`` and SB3's ``VecVideoRecorder`` (``python -m rl_zoo3.record_video``) call :meth:`render` once
    per step and keep one array per call, so they can only get every frame if each frame is a step:
    ``frame_per_step=True`` runs the primitive on the step that receives it, which returns (and renders) its first
    frame with the observation the primitive started from, reward 0, neither terminated nor truncated and
    ``info["frame_replay"] = True``; the following steps ignore their action and return the next frames the same
    way, and the one that returns the last frame returns the primitive's real observation, reward, termination and
    info. Episodes and rewards are unchanged; only the step count grows (one per frame). A step whose primitive
    took no frame (a zero-velocity primitive) still renders one, the current state. Rendering does not touch the
    physics: trajectories are bit-identical with and without it.

    .. rubric:: Version History

    * v0: the paper's tasks (square, triangle, pentagon, tighter square, round), primitives and reward, with the
      reward to go on success; ``render_every`` / ``frame_per_step`` frames during primitives; the real-robot
      tasks (tight round peg, waterproof connector, RJ45).
    """


PegInHoleEnv.__doc__ = fill_marker(document_settings(PegInHoleEnv.__doc__, SIM_SETTINGS), ".. observation-table::",
                                   observation_table())


class _FrameTap(Robot):
    """The env's robot as its controller sees it while frames are taken: every call is passed on unchanged, and
    after each one that advances the robot clock, ``on_advance`` takes the frames due (so frames are taken during
    a primitive without changing the controller or the robot)."""

    def __init__(self, robot: Robot, on_advance: Callable[[], None]) -> None:
        self._robot = robot
        self._on_advance = on_advance
        self.control_period = robot.control_period

    def read_state(self) -> ToolState:
        return self._robot.read_state()

    def command_twist(self, twist: np.ndarray) -> ToolState:
        state = self._robot.command_twist(twist)
        self._on_advance()
        return state

    def stop(self) -> ToolState:
        state = self._robot.stop()
        self._on_advance()
        return state

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        state = self._robot.move_to(position, quaternion)
        self._on_advance()
        return state

    def close(self) -> None:
        self._robot.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)  # optional, duck-typed methods such as tare()

