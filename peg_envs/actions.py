"""The action interfaces of the peg envs: how one action becomes one run of the primitive controller.

Each is mixed into an env of :mod:`peg_envs.env_base` and supplies its action space, its
``action_parameter_sizes`` and ``_act``:

* :class:`PrimitiveActions`: the paper's hybrid action ``(k, x)`` (:mod:`peg_envs.primitives`), one primitive per
  step, run to its exit;
* :class:`VelocityActions`: a Cartesian twist ``Box(6)`` held for a fixed number of control periods per step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from peg_envs.controller import PrimitiveResult
from peg_envs.env_base import PegEnvBase
from peg_envs.primitives import (
    ACTION_PARAMETER_SIZES,
    Primitive,
    capped_velocity,
    hybrid_action_space,
    make_primitive,
    validate_action,
)


class PrimitiveActions(PegEnvBase):
    """``Tuple(Discrete(3), Box(9))``: a hybrid action ``(k, x)`` (see :mod:`peg_envs.primitives`), or a ready-made
    :class:`~peg_envs.primitives.Primitive` (how :class:`peg_envs.wrappers.DiscretePrimitives` passes parameters
    the Box excludes, e.g. f_lim = inf)."""

    action_parameter_sizes: tuple[int, ...] | None = ACTION_PARAMETER_SIZES
    #: a step is one primitive, whose frames ``frame_per_step`` can hand out one per step
    _frames_per_primitive = True

    def _make_action_space(self) -> spaces.Tuple:
        return hybrid_action_space()

    def _act(self, action: Any) -> tuple[PrimitiveResult, str]:
        if isinstance(action, Primitive):
            primitive = action
        else:
            k, params = validate_action(action)
            primitive = make_primitive(k, params, self.primitive_config)
        return self.controller.run(primitive), primitive.kind.name.lower()


class VelocityActions(PegEnvBase):
    """``Box(-1, 1, (3 + len(rotation_axes),))``: a twist in units of ``v_max`` (linear) and ``w_max`` (angular),
    each norm capped at 1 as in the primitives, held for :attr:`control_periods` control periods with the
    controller's safety checks (:meth:`~peg_envs.controller.PrimitiveController.hold`). The angular part holds
    the components of :attr:`rotation_axes` only (the others are 0). Out-of-bounds values are clipped; a wrong
    shape or a NaN / infinite entry raises ``ValueError``."""

    action_parameter_sizes: tuple[int, ...] | None = None
    #: a step is a fixed slice of robot time: ``render_every = control_periods`` gives one frame per step
    _frames_per_primitive = False
    #: robot control periods one step holds its twist (set by the env)
    control_periods: int
    #: the axes the action's angular velocity components turn about, in the order "xyz" (set by the env)
    rotation_axes: str = "xyz"
    #: robot time one step holds its twist (s; set by :meth:`_set_step_limit`)
    step_duration: float

    def _set_step_limit(self, max_steps: int | None) -> None:
        """Set :attr:`step_duration` and the truncation :attr:`max_steps`; ``None``: the robot time of ``max_primitives``
        primitives that each run at full speed over their whole travel, so the velocity agent can move as far."""
        self.step_duration = self.control_periods * self.robot.control_period
        budget = self.max_primitives * self.primitive_config.translation_limit / self.primitive_config.v_max
        # the small margin keeps a budget that is a whole number of steps from rounding up on float error
        self.max_steps = max_steps if max_steps is not None else math.ceil(budget / self.step_duration - 1e-9)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {self.max_steps}")

    def _make_action_space(self) -> spaces.Box:
        # the action's angular components' indices in (wx, wy, wz): derived here, once, not on every step
        self._rotation_index = ["xyz".index(axis) for axis in self.rotation_axes]
        return spaces.Box(-1.0, 1.0, (3 + len(self.rotation_axes),), dtype=np.float32)

    def _act(self, action: Any) -> tuple[PrimitiveResult, str]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"a twist action has shape {self.action_space.shape} (rotation_axes={self.rotation_axes!r}), "
                             f"got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"a twist action must be finite, got {a}")
        a = np.clip(a, -1.0, 1.0)
        angular = np.zeros(3)
        angular[self._rotation_index] = a[3:]
        config = self.primitive_config
        twist = np.concatenate([capped_velocity(a[:3], config.min_speed_fraction) * config.v_max,
                                capped_velocity(angular, config.min_speed_fraction) * config.w_max])
        return self.controller.hold(twist, self.control_periods), "velocity"
