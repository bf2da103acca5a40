"""The paper's three insertion primitives, their parameter bounds and the hybrid action space.

A primitive is data (:class:`Primitive`): a commanded twist, a force limit, a travel limit and a time-out;
:mod:`peg_envs.controller` executes it. The agent's action is ``(k, x)`` with ``k`` in {0, 1, 2}
(translation, rotation, insertion) and ``x`` the parameters of all three primitives concatenated:

=====  ===========  ===============================================  ==================
slice  primitive    parameters                                       bounds
=====  ===========  ===============================================  ==================
0:4    translation  (vx, vy, vz) in units of ``v_max``, f_lim (N)    [-1, 1]^3, [0, 5]
4:8    rotation     (w_roll, w_pitch, w_yaw) in units of ``w_max``,  [-1, 1]^3, [0, 5]
                    f_lim (N)
8:9    insertion    f_lim (N)                                        [0, 5]
=====  ===========  ===============================================  ==================

Conventions where the paper is silent or ambiguous:

* **Speed.** The velocity vector sets direction and speed; its norm is capped at 1 (the paper's ``v_max``
  bounds the speed, not each component), so a parameter vector longer than 1 moves at full speed.
* **Rotation speed.** The paper writes "0.5 cm/s or rad/s". 0.5 rad/s (29 deg/s) is far faster than any
  insertion motion and would sweep the peg's rim at 18 mm/s, more than three times the translation speed,
  so impacts and impedance lag would grow accordingly. The default ``w_max`` = 0.1 rad/s keeps the rim of
  these pegs (radius up to 41 mm) at or below the 5 mm/s translation speed, so contact speeds are the same
  for all three primitives, and a 4 degree rotation takes 0.7 s. It is a keyword.
* **Force limit of a rotation.** The paper's exit test ``|<v_d, F_ext>| / |v_d| > f_lim`` with the 6-D
  twist and wrench projects the wrench on the rotation axis: that is the torque about the axis, the only
  part of the contact that resists the rotation (a force through the tip does not). To keep ``f_lim`` in
  N, the torque is divided by a lever arm (``rotation_lever_arm``, default 25 mm, about the peg's
  half-width): the rotation stops when ``|<w_hat, tau>| / lever_arm > f_lim``, i.e. when a contact at the
  peg's rim pushes back with more than ``f_lim``.
* **Zero velocity.** A translation or rotation whose speed is under ``min_speed_fraction`` of the maximum
  has no direction; it does not move and exits at once with reason ``"no_motion"``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from peg_envs.config import PrimitiveConfig

#: number of Box entries owned by each discrete action, in order (translation, rotation, insertion)
ACTION_PARAMETER_SIZES: tuple[int, ...] = (4, 4, 1)
F_LIM_MAX = 5.0  # N, the paper's bound on f_lim

PARAM_LOW = np.array([-1.0, -1.0, -1.0, 0.0, -1.0, -1.0, -1.0, 0.0, 0.0], dtype=np.float32)
PARAM_HIGH = np.array([1.0, 1.0, 1.0, F_LIM_MAX, 1.0, 1.0, 1.0, F_LIM_MAX, F_LIM_MAX], dtype=np.float32)


class PrimitiveType(enum.IntEnum):
    TRANSLATION = 0
    ROTATION = 1
    INSERTION = 2


def hybrid_action_space(seed: int | None = None) -> spaces.Tuple:
    """``Tuple(Discrete(3), Box(9))``: the primitive type and the parameters of all three primitives."""
    return spaces.Tuple(
        (spaces.Discrete(len(ACTION_PARAMETER_SIZES)), spaces.Box(PARAM_LOW, PARAM_HIGH, dtype=np.float32)),
        seed=seed,
    )


@dataclass(frozen=True)
class Primitive:
    """One primitive, in SI units.

    :param kind: translation, rotation or insertion
    :param twist: commanded twist (vx, vy, vz, wx, wy, wz) in the robot base frame (m/s, rad/s)
    :param f_lim: force limit (N)
    :param travel_limit: distance (m) for a translation or insertion, angle (rad) for a rotation
    :param timeout: longest duration (s)
    :param lever_arm: lever arm turning a torque about the rotation axis into a force (m); rotations only
    """

    kind: PrimitiveType
    twist: np.ndarray
    f_lim: float
    travel_limit: float
    timeout: float
    lever_arm: float = 0.025

    @property
    def is_rotation(self) -> bool:
        return self.kind is PrimitiveType.ROTATION


def validate_action(action, n_params: int = sum(ACTION_PARAMETER_SIZES)) -> tuple[int, np.ndarray]:
    """Check a hybrid action ``(k, x)`` and return ``k`` as int and ``x`` as a float array.

    Raises ``ValueError`` for a ``k`` outside {0, 1, 2}, an ``x`` of the wrong shape, or a NaN / infinite
    parameter. Finite parameters outside the Box are *not* rejected here: :func:`make_primitive` clips them.
    """
    try:
        k, x = action
    except (TypeError, ValueError) as err:
        raise ValueError(f"a hybrid action is a pair (k, parameters), got {action!r}") from err
    if isinstance(k, np.ndarray) and k.shape == ():
        k = k.item()
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
        raise ValueError(f"primitive type k must be an integer in 0..{len(ACTION_PARAMETER_SIZES) - 1}, got {k!r}")
    k = int(k)
    if not 0 <= k < len(ACTION_PARAMETER_SIZES):
        raise ValueError(f"primitive type k must be in 0..{len(ACTION_PARAMETER_SIZES) - 1}, got {k}")
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (n_params,):
        raise ValueError(f"parameters must have shape ({n_params},), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"parameters must be finite, got {x}")
    return k, x


def parameter_slice(k: int) -> slice:
    """The Box entries owned by primitive type ``k``."""
    start = sum(ACTION_PARAMETER_SIZES[:k])
    return slice(start, start + ACTION_PARAMETER_SIZES[k])


# each primitive type's slice of the parameters and its bounds there (float64, as the parameters are clipped)
_PARAMETER_BOUNDS = tuple(
    (parameter_slice(k), PARAM_LOW[parameter_slice(k)].astype(np.float64), PARAM_HIGH[parameter_slice(k)].astype(np.float64))
    for k in range(len(ACTION_PARAMETER_SIZES))
)
_TYPES = tuple(PrimitiveType)


def capped_velocity(v: np.ndarray, min_speed_fraction: float) -> np.ndarray:
    """A velocity in units of the maximum speed with its norm capped at 1; under ``min_speed_fraction`` it is zero.

    The cap makes the maximum bound the speed, not each component; a zero result means "no motion".
    """
    v = np.array(v, dtype=np.float64)
    norm = float(np.linalg.norm(v))
    if norm > 1.0:
        v /= norm
    elif norm < min_speed_fraction:
        v[:] = 0.0
    return v


def make_primitive(k: int, params: np.ndarray, config: PrimitiveConfig = PrimitiveConfig()) -> Primitive:
    """Primitive ``k`` from the full parameter vector (only its own slice is read).

    Parameters are clipped to the Box (the convention for continuous actions, as SB3 clips them), then the
    velocity vector's norm is capped at 1.
    """
    if not 0 <= k < len(_TYPES):
        raise ValueError(f"primitive type k must be in 0..{len(_TYPES) - 1}, got {k}")
    where, low, high = _PARAMETER_BOUNDS[k]
    x = np.minimum(np.maximum(params[where], low), high)  # np.clip's work without its Python wrapper
    kind = _TYPES[k]
    twist = np.zeros(6)
    if kind is PrimitiveType.INSERTION:
        twist[2] = -config.v_max
        return Primitive(kind, twist, float(x[0]), config.translation_limit, config.timeout)
    direction = capped_velocity(x[:3], config.min_speed_fraction)
    if kind is PrimitiveType.TRANSLATION:
        twist[:3] = direction * config.v_max
        return Primitive(kind, twist, float(x[3]), config.translation_limit, config.timeout)
    twist[3:] = direction * config.w_max
    return Primitive(kind, twist, float(x[3]), config.rotation_limit, config.timeout, config.rotation_lever_arm)
