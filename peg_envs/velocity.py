"""The continuous velocity-control baseline (ids ``Peg<Task>Velocity-v0``, for SAC): the simulated cell of
:class:`~peg_envs.peg_in_hole.PegInHoleEnv` under the velocity action interface of :mod:`peg_envs.actions`."""

from __future__ import annotations

import math
from typing import Any

from peg_envs.actions import VelocityActions
from peg_envs.geometry import PegShape
from peg_envs.peg_in_hole import PegSimEnv


class PegVelocityEnv(VelocityActions, PegSimEnv):
    """## Description

    The paper's continuous-control baseline: a Cartesian twist held for ``control_periods`` robot control periods
    per step, on the same robot, task, safety checks, observation, reward and reset as
    :class:`~peg_envs.peg_in_hole.PegInHoleEnv`; only the action interface differs.

    ## Action Space

    ``Box(-1, 1, (3 + len(rotation_axes),))``, float32; ``Box(6)`` by default:

    =====  ===================================================  ========================
    index  meaning                                              bounds
    =====  ===================================================  ========================
    0:3    tip velocity (vx, vy, vz) in units of ``v_max``      [-1, 1], norm capped at 1
    3:     angular velocity about ``rotation_axes`` (default    [-1, 1], norm capped at 1
           wx, wy, wz) in units of ``w_max``
    =====  ===================================================  ========================

    ``rotation_axes="z"`` gives ``Box(4)``, (vx, vy, vz, wz): the degrees of freedom the discrete baseline moves
    (:mod:`peg_envs.wrappers`), and the ones the task leaves uncertain; the shipped ``sac.yml`` uses it (random
    roll and pitch rates tilt the upright peg into the 20 degree safety limit, see docs/peg_envs.md, "Baselines").

    The norms are capped as in the hybrid env, so the tool never moves faster than the primitives do
    (0.5 cm/s, 0.1 rad/s by default). Out-of-bounds values are clipped; a wrong shape or a NaN / infinite
    entry raises ``ValueError``. :attr:`action_parameter_sizes` is ``None``: not a hybrid action.

    The twist is held for ``control_periods`` x the robot's control period (default 10 x 30 ms = 0.3 s), with no
    force or travel limit and no stop between steps, so consecutive steps make one continuous motion. At full
    speed a step moves 1.5 mm, and pushing into a rigid contact for one step builds up about 3 N (2000 N/m x
    1.5 mm), the scale of the primitives' f_lim: the agent can react to a contact long before the safety limit.
    The safety checks of the primitive controller (force, torque, workspace, tilt) run after every control
    period; a violation stops the robot and ends the episode.

    ## Observation Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Box(18)`` in the nominal hole frame (:mod:`peg_envs.task`).

    ## Rewards

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`, per step: ``10 ** (3 - d)``, on success times ``1 +`` the steps
    left (``success_reward_to_go``, see :class:`~peg_envs.task.PegTask`).

    ## Starting State

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same draw from the same seed).

    ## Episode End

    **Termination** on success, a safety stop or an unstable simulation, as the hybrid env. **Truncation** after
    :attr:`max_steps` steps: the same simulated time as ``max_primitives`` primitives that each run at full
    speed over their whole travel, ``translation_limit / v_max`` = 5 s each (the longest a full-speed translation
    or insertion runs; in the same time the velocity agent can move as far as H such primitives, H x 25 mm).
    ``max_steps = ceil(max_primitives x 5 s / 0.3 s)``: 334 steps (100.2 s) for the default H = 20, 167 steps
    (50.1 s) for H = 10. Slower primitives, up to their 10 s time-out, could take longer but cover no more
    distance.

    **Info** as the hybrid env's, with ``primitive`` = ``"velocity"``, ``exit_reason`` = ``"held"``, ``"safety"``
    or ``"fault"``, ``travel`` the distance the tip moved (m) and ``n_primitives`` the steps taken.

    ## Arguments

    :param shape: as :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (default "square")
    :param control_periods: robot control periods (30 ms each by default) one step holds its twist (default 10)
    :param rotation_axes: the axes of the action's angular velocity components, a subset of "xyz" in that order
        (default "xyz": the full twist); the angular velocity about the others is held at 0
    :param max_steps: steps before truncation; default ``None``: from ``max_primitives`` as under Episode End
    :param env_kwargs: every keyword of :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (units and defaults there):
        ``max_primitives`` (default 20) is the H whose time budget the episode gets, ``v_max`` and ``w_max``
        scale the action, ``translation_limit / v_max`` sets the time budget per primitive; ``frame_per_step`` is
        refused (``render_every = control_periods`` gives one frame per step)

    ## Version History

    * v0: a 6-D twist per 0.3 s step, 334 steps = the time of 20 full-speed primitives. Moved from
      ``peg_envs.wrappers`` to :mod:`peg_envs.velocity` (issue 15; still importable from there). Keyword
      ``rotation_axes`` (default unchanged, the full twist).
    """

    def __init__(self, shape: str | PegShape = "square", *, control_periods: int = 10, max_steps: int | None = None,
                 rotation_axes: str = "xyz", **env_kwargs: Any) -> None:
        if control_periods < 1:
            raise ValueError(f"control_periods must be at least 1, got {control_periods}")
        if not isinstance(rotation_axes, str) or "".join(a for a in "xyz" if a in rotation_axes) != rotation_axes:
            raise ValueError(f"rotation_axes must be a subset of 'xyz' in that order (e.g. 'z'), got {rotation_axes!r}")
        self.control_periods = control_periods
        self.rotation_axes = rotation_axes
        super().__init__(shape, **env_kwargs)
        self.step_duration = control_periods * self.robot.control_period
        budget = self.max_primitives * self.primitive_config.translation_limit / self.primitive_config.v_max
        # the small margin keeps a budget that is a whole number of steps from rounding up on float error
        self.max_steps = max_steps if max_steps is not None else math.ceil(budget / self.step_duration - 1e-9)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {self.max_steps}")
