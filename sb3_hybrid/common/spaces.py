"""The hybrid (parameterized) action space: validation, parameter layout and scaling.

A hybrid action space is ``gymnasium.spaces.Tuple((Discrete(K), Box(low, high, (P,))))``: a discrete
choice ``k`` among ``K`` actions plus one flat Box holding the continuous parameters of ALL ``K`` actions,
concatenated in the order of the discrete actions. The *layout* says how many Box entries each discrete
action owns (an action may own none).

Declaring the layout: an environment sets the public attribute ``action_parameter_sizes`` (a tuple of
``K`` non-negative ints summing to ``P``), e.g. ``(4, 4, 1)`` for three actions owning 4, 4 and 1
parameters. The attribute is read through wrappers and VecEnvs, so the env's module never needs to import
this package. Algorithms also accept ``action_parameter_sizes=`` directly. Without a declaration the
layout is inferred only when it is unambiguous in the sense used here: ``P`` divisible by ``K`` gives the
equal split ``P // K`` per action; anything else is an error asking for a declaration.

What an environment receives per step is ``(k, x)``: ``k`` an int in ``[0, K)`` and ``x`` the float32
array of shape ``(P,)`` holding every action's parameters; the env reads ``x[offsets[k]:offsets[k + 1]]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

#: name of the env attribute that declares the parameter layout
LAYOUT_ATTRIBUTE = "action_parameter_sizes"


class HybridActionSpaceError(ValueError):
    """An action space, a parameter layout or an action does not have the hybrid structure."""


@dataclass(frozen=True)
class HybridActionLayout:
    """Everything an algorithm needs to know about a validated hybrid action space.

    :param n_discrete: number K of discrete actions
    :param parameter_sizes: number of Box entries owned by each discrete action (K ints summing to P)
    :param low: lower bounds of the parameter Box, shape (P,)
    :param high: upper bounds of the parameter Box, shape (P,)
    """

    n_discrete: int
    parameter_sizes: tuple[int, ...]
    low: np.ndarray
    high: np.ndarray

    @property
    def n_parameters(self) -> int:
        """Total number P of continuous parameters."""
        return int(sum(self.parameter_sizes))

    @property
    def offsets(self) -> tuple[int, ...]:
        """K + 1 boundaries: action k owns entries ``offsets[k]:offsets[k + 1]``."""
        return (0, *np.cumsum(self.parameter_sizes).tolist())

    def parameter_slice(self, k: int) -> slice:
        """Slice of the parameter vector owned by discrete action ``k``."""
        return slice(self.offsets[k], self.offsets[k + 1])

    def parameter_mask(self) -> np.ndarray:
        """(K, P) float matrix: row k is 1 on the entries that action k owns and 0 elsewhere."""
        mask = np.zeros((self.n_discrete, self.n_parameters), dtype=np.float32)
        for k in range(self.n_discrete):
            mask[k, self.parameter_slice(k)] = 1.0
        return mask

    def scale(self, parameters: np.ndarray) -> np.ndarray:
        """Map parameters from ``[low, high]`` to ``[-1, 1]`` (any leading batch shape)."""
        return 2.0 * (parameters - self.low) / (self.high - self.low) - 1.0

    def unscale(self, scaled: np.ndarray) -> np.ndarray:
        """Map parameters from ``[-1, 1]`` back to ``[low, high]`` (any leading batch shape)."""
        return self.low + 0.5 * (scaled + 1.0) * (self.high - self.low)


def check_hybrid_structure(action_space: spaces.Space) -> tuple[spaces.Discrete, spaces.Box]:
    """Check that ``action_space`` is ``Tuple((Discrete(K), Box(low, high, (P,))))`` with finite bounds; return its parts.

    :raises HybridActionSpaceError: naming what is wrong
    """
    if not isinstance(action_space, spaces.Tuple):
        raise HybridActionSpaceError(
            f"A hybrid action space must be Tuple((Discrete(K), Box(low, high, (P,)))), got {action_space!r}"
        )
    if len(action_space.spaces) != 2:
        raise HybridActionSpaceError(
            f"A hybrid action space is a Tuple of exactly 2 spaces (Discrete, Box), got {len(action_space.spaces)}: "
            f"{action_space!r}"
        )
    discrete, box = action_space.spaces
    if isinstance(discrete, spaces.Tuple) or isinstance(box, spaces.Tuple):
        raise HybridActionSpaceError(f"Nested Tuple spaces are not supported in a hybrid action space: {action_space!r}")
    if not isinstance(discrete, spaces.Discrete):
        raise HybridActionSpaceError(
            f"The first element of a hybrid action space must be Discrete(K), got {discrete!r} "
            "(MultiDiscrete and MultiBinary are not supported: flatten them into one Discrete)"
        )
    if int(discrete.start) != 0:
        raise HybridActionSpaceError(f"The Discrete part must start at 0, got start={discrete.start}")
    if not isinstance(box, spaces.Box):
        raise HybridActionSpaceError(f"The second element of a hybrid action space must be a Box, got {box!r}")
    if len(box.shape) != 1:
        raise HybridActionSpaceError(f"The parameter Box must be one-dimensional (P,), got shape {box.shape}")
    if not (np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))):
        raise HybridActionSpaceError(f"The parameter Box must have finite bounds, got low={box.low}, high={box.high}")
    if np.any(box.high <= box.low):
        raise HybridActionSpaceError(f"The parameter Box needs high > low everywhere, got low={box.low}, high={box.high}")
    return discrete, box


def hybrid_action_layout(
    action_space: spaces.Space, parameter_sizes: Sequence[int] | None = None
) -> HybridActionLayout:
    """Validate a hybrid action space and return its layout.

    :param action_space: the space to check
    :param parameter_sizes: the number of Box entries owned by each discrete action; ``None`` infers the
        equal split when the Box size is divisible by the number of discrete actions
    :return: the layout
    :raises HybridActionSpaceError: naming what is wrong
    """
    discrete, box = check_hybrid_structure(action_space)
    n_discrete, n_parameters = int(discrete.n), int(box.shape[0])
    if parameter_sizes is None:
        if n_parameters % n_discrete != 0:
            raise HybridActionSpaceError(
                f"Cannot infer which of the {n_parameters} parameters belong to which of the {n_discrete} discrete "
                f"actions: declare the layout with the env attribute `{LAYOUT_ATTRIBUTE}` (one size per discrete "
                f"action) or pass `{LAYOUT_ATTRIBUTE}=` to the algorithm"
            )
        sizes = (n_parameters // n_discrete,) * n_discrete
    else:
        sizes = tuple(int(s) for s in parameter_sizes)
        if len(sizes) != n_discrete:
            raise HybridActionSpaceError(
                f"`{LAYOUT_ATTRIBUTE}` must give one size per discrete action ({n_discrete}), got {len(sizes)}: {sizes}"
            )
        if any(s < 0 for s in sizes):
            raise HybridActionSpaceError(f"`{LAYOUT_ATTRIBUTE}` must be non-negative, got {sizes}")
        if sum(sizes) != n_parameters:
            raise HybridActionSpaceError(
                f"`{LAYOUT_ATTRIBUTE}` {sizes} adds up to {sum(sizes)} but the parameter Box has {n_parameters} entries"
            )
    return HybridActionLayout(
        n_discrete=n_discrete,
        parameter_sizes=sizes,
        low=box.low.astype(np.float32),
        high=box.high.astype(np.float32),
    )


def declared_parameter_sizes(env: Any) -> tuple[int, ...] | None:
    """Read the layout an env declares, through Gymnasium wrappers and SB3 VecEnvs; ``None`` if undeclared.

    :param env: a Gymnasium env (possibly wrapped) or an SB3 VecEnv
    """
    if env is None:
        return None
    if hasattr(env, "num_envs") and hasattr(env, "has_attr"):  # an SB3 VecEnv
        # has_attr first: a missing attribute read through get_attr kills SubprocVecEnv's workers.
        if not env.has_attr(LAYOUT_ATTRIBUTE):
            return None
        values = env.get_attr(LAYOUT_ATTRIBUTE)
        declared = {tuple(int(s) for s in v) for v in values if v is not None}
        if len(declared) > 1:
            raise HybridActionSpaceError(f"The envs of one VecEnv declare different `{LAYOUT_ATTRIBUTE}`: {declared}")
        return declared.pop() if declared else None
    try:
        value = env.get_wrapper_attr(LAYOUT_ATTRIBUTE) if hasattr(env, "get_wrapper_attr") else getattr(env, LAYOUT_ATTRIBUTE)
    except AttributeError:
        return None
    return None if value is None else tuple(int(s) for s in value)


def check_hybrid_action(action: Any, layout: HybridActionLayout) -> tuple[int, np.ndarray]:
    """Validate one ``(k, x)`` action and return it as ``(int, float32 array)``.

    :param action: the action, a pair ``(k, x)``
    :param layout: the layout of the space the action should belong to
    :raises HybridActionSpaceError: for a wrong structure, a k out of range, a wrong x shape or NaN parameters
    """
    if not isinstance(action, (tuple, list)) or len(action) != 2:
        raise HybridActionSpaceError(f"A hybrid action is a pair (k, x), got {action!r}")
    k, x = action
    if np.ndim(k) != 0 or not float(k).is_integer():
        raise HybridActionSpaceError(f"The discrete part k of a hybrid action must be an integer, got {k!r}")
    k = int(k)
    if not 0 <= k < layout.n_discrete:
        raise HybridActionSpaceError(f"Discrete action k={k} is outside [0, {layout.n_discrete})")
    x = np.asarray(x, dtype=np.float32)
    if x.shape != (layout.n_parameters,):
        raise HybridActionSpaceError(f"Parameters x must have shape ({layout.n_parameters},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise HybridActionSpaceError(f"Parameters x must be finite, got {x}")
    return k, x
