"""The continuous velocity-control baseline (ids ``Peg<Task>Velocity-v0``, for SAC): the simulated cell of
:class:`~peg_envs.peg_in_hole.PegInHoleEnv` under the velocity action interface of :mod:`peg_envs.actions`."""

from __future__ import annotations

from typing import Any

from peg_envs.actions import VelocityActions
from peg_envs.config import (
    VELOCITY_SETTINGS,
    EthernetConfig,
    SceneConfig,
    VelocityConfig,
    WaterproofConfig,
    document_settings,
    read_settings,
    settings_of,
)
from peg_envs.geometry import PegShape
from peg_envs.peg_in_hole import PegSimEnv


class PegVelocityEnv(VelocityActions, PegSimEnv):
    """The continuous velocity-control baseline (ids ``Peg<Task>Velocity-v0``, for SAC).

    .. rubric:: Description

    The paper's continuous-control baseline: a Cartesian twist held for ``control_periods`` robot control periods
    per step, on the robot, task, safety checks, observation, reward and reset of
    :class:`~peg_envs.peg_in_hole.PegInHoleEnv`, the main env, whose docstring details them; only the action
    interface differs.

    .. rubric:: Action Space

    ``Box(-1, 1, (3 + len(rotation_axes),))``, float32; ``Box(6)`` by default:

    =====  ===================================================  =========================
    index  meaning                                              bounds
    =====  ===================================================  =========================
    0:3    tip velocity (vx, vy, vz) in units of ``v_max``      [-1, 1], norm capped at 1
    3:     angular velocity about ``rotation_axes`` (default    [-1, 1], norm capped at 1
           wx, wy, wz) in units of ``w_max``
    =====  ===================================================  =========================

    ``rotation_axes="z"`` gives ``Box(4)``, (vx, vy, vz, wz): the degrees of freedom the discrete baseline moves
    and the task leaves uncertain; the shipped ``sac.yml`` uses it (random roll and pitch rates tilt the upright
    peg into the safety limit, see docs/peg_envs.md, "Baselines"). The norms are capped as in the hybrid env, so
    the tool never moves faster than the primitives do. Out-of-bounds values are clipped; a wrong shape or a NaN /
    infinite entry raises ``ValueError``. :attr:`action_parameter_sizes` is ``None``: not a hybrid action.

    The twist is held with no force or travel limit and no stop between steps, so consecutive steps make one
    continuous motion; the controller's safety checks (force, torque, workspace, tilt) run after every control
    period, and a violation stops the robot and ends the episode.

    .. rubric:: Observation Space

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`: ``Box(18)`` in the nominal hole frame.

    .. rubric:: Rewards

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv`, per step.

    .. rubric:: Starting State

    As :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (the same draw from the same seed).

    .. rubric:: Episode End

    **Termination** as :class:`~peg_envs.peg_in_hole.PegInHoleEnv`. **Truncation** after :attr:`max_steps` steps:
    by default the robot time of ``max_primitives`` primitives that each run at full speed over their whole travel
    (``translation_limit / v_max`` each), ``ceil(max_primitives * translation_limit / v_max / step time)``, in which
    the velocity agent can move as far as that many primitives. **Info** as the hybrid env's, with ``primitive`` =
    ``"velocity"``, ``exit_reason`` = ``"held"``, ``"safety"`` or ``"fault"``, ``travel`` the distance the tip moved
    (m) and ``n_primitives`` the steps taken.

    .. rubric:: Arguments

    The keywords of the velocity interface below, and every keyword of
    :class:`~peg_envs.peg_in_hole.PegInHoleEnv` (``frame_per_step`` is refused: ``render_every = control_periods``
    gives one frame per step); all are declared in :mod:`peg_envs.config`
    (:data:`~peg_envs.config.VELOCITY_SETTINGS`).

    .. settings-table::

    .. rubric:: Version History

    * v0: a 6-D twist per step of 10 control periods, truncated after the time of ``max_primitives`` full-speed
      primitives; keyword ``rotation_axes``. The class is importable from :mod:`peg_envs.wrappers` too.
    """

    def __init__(self, shape: str | PegShape | WaterproofConfig | EthernetConfig = SceneConfig.shape, **settings: Any) -> None:
        given = read_settings(VELOCITY_SETTINGS, {"shape": shape, **settings}, type(self).__name__)
        velocity = VelocityConfig(**given.get(VelocityConfig, {}))
        self.control_periods = velocity.control_periods
        self.rotation_axes = velocity.rotation_axes
        own = {s.keyword for s in settings_of(VelocityConfig)}
        super().__init__(shape, **{name: value for name, value in settings.items() if name not in own})
        self._set_step_limit(velocity.max_steps)


PegVelocityEnv.__doc__ = document_settings(PegVelocityEnv.__doc__, settings_of(VelocityConfig))
