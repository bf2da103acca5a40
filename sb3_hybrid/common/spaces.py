"""The hybrid (parameterized) action space: validation, parameter layout, scaling and the env's action form.

Inside this package a hybrid action is always *flat*: ``(k, x)`` with ``k`` a discrete choice among ``K``
actions and ``x`` one float32 vector holding the continuous parameters of ALL ``K`` actions, concatenated in
the order of the discrete actions. The *layout* says how many entries of ``x`` each discrete action owns (an
action may own none).

An environment may write its action space in any of three *forms* (:class:`HybridActionForm` converts):

- ``"flat"``: ``Tuple((Discrete(K), Box(low, high, (P,))))``; the env steps with ``(k, x)``, ``x`` of shape
  ``(P,)``, and reads ``x[offsets[k]:offsets[k + 1]]``. The layout is declared by the public env attribute
  ``action_parameter_sizes`` (a tuple of ``K`` non-negative ints summing to ``P``), e.g. ``(4, 4, 1)``; the
  attribute is read through wrappers and VecEnvs, so the env's module never needs to import this package.
  Algorithms also accept ``action_parameter_sizes=`` directly. Without a declaration the layout is inferred
  only when it is unambiguous: ``P`` divisible by ``K`` gives the equal split ``P // K`` per action; anything
  else is an error asking for a declaration.
- ``"nested"``: ``Tuple((Discrete(K), Tuple((Box_0, ..., Box_{K-1}))))``, one Box per discrete action (the
  form of Platform, Robot Soccer Goal and Half Field Offense); the env steps with ``(k, (x_0, ..., x_{K-1}))``.
- ``"per_action"``: ``Tuple((Discrete(K), Box_0, ..., Box_{m-1}))`` with ``2 <= m <= K``; the env steps with
  ``(k, x_0, ..., x_{m-1})``. Actions ``m .. K-1``, whose Box is left out, own no parameters.

In the two per-action forms the layout is the Boxes' sizes (a Box of shape ``(0,)`` is a parameterless
action), each Box keeps its own bounds and dtype, and each ``x_i`` the env receives is an array of its Box's
shape and dtype. Every Box must be one-dimensional with finite bounds (the networks work in ``[-1, 1]``).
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


#: the forms an env may write a hybrid action space in (see the module docstring)
FLAT, NESTED, PER_ACTION = "flat", "nested", "per_action"
ACTION_FORMS = (FLAT, NESTED, PER_ACTION)

#: a hybrid action as the algorithms handle it inside: ``(k, x)`` with the parameters of all K actions in x
FlatHybridAction = tuple[int, np.ndarray]

_FORMS_HINT = (
    "Tuple((Discrete(K), Box(low, high, (P,)))), Tuple((Discrete(K), Tuple((Box_0, ..., Box_K-1)))) or "
    "Tuple((Discrete(K), Box_0, ..., Box_K-1))"
)


def _check_discrete(discrete: spaces.Space) -> spaces.Discrete:
    if isinstance(discrete, spaces.Tuple):
        raise HybridActionSpaceError(
            f"Nested Tuple spaces are not supported as the first element of a hybrid action space: it must be "
            f"Discrete(K), got {discrete!r}"
        )
    if not isinstance(discrete, spaces.Discrete):
        raise HybridActionSpaceError(
            f"The first element of a hybrid action space must be Discrete(K), got {discrete!r} "
            "(MultiDiscrete and MultiBinary are not supported: flatten them into one Discrete)"
        )
    if int(discrete.start) != 0:
        raise HybridActionSpaceError(f"The Discrete part must start at 0, got start={discrete.start}")
    return discrete


def _check_box(box: spaces.Space, name: str, floating: bool) -> spaces.Box:
    """Check one parameter Box: 1-D, finite bounds, high > low, and (per-action Boxes) a float dtype.

    :param box: the space to check (already known to be a Box)
    :param name: how the error messages name it, e.g. "The parameter Box of action 1"
    :param floating: whether to require a floating-point dtype (the per-action forms cast to the Box's dtype)
    """
    assert isinstance(box, spaces.Box)
    if len(box.shape) != 1:
        raise HybridActionSpaceError(f"{name} must be one-dimensional (P,), got shape {box.shape}")
    if not (np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))):
        raise HybridActionSpaceError(
            f"{name} must have finite bounds (the parameters are scaled to [-1, 1]), got low={box.low}, high={box.high}"
        )
    if np.any(box.high <= box.low):
        raise HybridActionSpaceError(f"{name} needs high > low everywhere, got low={box.low}, high={box.high}")
    if floating and not np.issubdtype(box.dtype, np.floating):
        raise HybridActionSpaceError(f"{name} must have a floating-point dtype, got {box.dtype}")
    return box


def check_hybrid_structure(action_space: spaces.Space) -> tuple[spaces.Discrete, spaces.Box]:
    """Check that ``action_space`` is the flat form ``Tuple((Discrete(K), Box(low, high, (P,))))`` with finite bounds;
    return its parts. :func:`hybrid_action_parts` accepts all three forms.

    :param action_space: the space to check
    :raises HybridActionSpaceError: naming what is wrong
    """
    form, discrete, boxes = hybrid_action_parts(action_space)
    if form != FLAT:
        raise HybridActionSpaceError(
            f"Expected the flat form Tuple((Discrete(K), Box(P))), got the {form} form {action_space!r}"
        )
    return discrete, boxes[0]


def hybrid_action_parts(action_space: spaces.Space) -> tuple[str, spaces.Discrete, tuple[spaces.Box, ...]]:
    """Check that ``action_space`` is a hybrid action space in one of the three forms; return the form, the
    Discrete part and the parameter Boxes (one for the flat form; those written out for the per-action forms).

    :param action_space: the space to check
    :raises HybridActionSpaceError: naming what is wrong
    """
    if not isinstance(action_space, spaces.Tuple):
        raise HybridActionSpaceError(f"A hybrid action space must be a Tuple, one of {_FORMS_HINT}, got {action_space!r}")
    if len(action_space.spaces) < 2:
        raise HybridActionSpaceError(
            "A hybrid action space is a Tuple of a Discrete(K) followed by the parameters (at least 2 spaces), got "
            f"{len(action_space.spaces)}: {action_space!r}"
        )
    discrete = _check_discrete(action_space.spaces[0])
    n_discrete = int(discrete.n)
    rest = action_space.spaces[1:]
    if len(rest) == 1 and isinstance(rest[0], spaces.Tuple):
        inner = rest[0].spaces
        if len(inner) != n_discrete:
            raise HybridActionSpaceError(
                f"The inner Tuple of a nested hybrid action space must hold one Box per discrete action: Discrete("
                f"{n_discrete}) but {len(inner)} spaces in {rest[0]!r} (use Box(low, high, (0,)) for an action "
                "without parameters)"
            )
        return NESTED, discrete, tuple(_per_action_box(space, i) for i, space in enumerate(inner))
    if len(rest) == 1:
        if not isinstance(rest[0], spaces.Box):
            raise HybridActionSpaceError(
                f"The second element of a hybrid action space must be a Box or a Tuple of Boxes (one per discrete "
                f"action), got {rest[0]!r}"
            )
        return FLAT, discrete, (_check_box(rest[0], "The parameter Box", floating=False),)
    if len(rest) > n_discrete:
        raise HybridActionSpaceError(
            f"A per-action hybrid action space holds at most one Box per discrete action: Discrete({n_discrete}) but "
            f"{len(rest)} Boxes in {action_space!r}"
        )
    return PER_ACTION, discrete, tuple(_per_action_box(space, i) for i, space in enumerate(rest))


def _per_action_box(space: spaces.Space, index: int) -> spaces.Box:
    if isinstance(space, spaces.Tuple):
        raise HybridActionSpaceError(
            f"Nested Tuple spaces are not supported as the parameters of action {index}: each action's parameters "
            f"are one Box, got {space!r}"
        )
    if not isinstance(space, spaces.Box):
        raise HybridActionSpaceError(f"The parameters of action {index} must be a Box, got {space!r}")
    return _check_box(space, f"The parameter Box of action {index}", floating=True)


@dataclass(frozen=True, eq=False)
class HybridActionForm:
    """How an env writes its hybrid actions, and the conversion between that form and the flat ``(k, x)`` used inside.

    Built by :func:`hybrid_action_form`; an algorithm builds one (``model.action_form``) and hands it to its policy,
    which hands its layout to the actor and the critic.

    :param form: ``"flat"``, ``"nested"`` or ``"per_action"`` (see the module docstring)
    :param layout: the flat layout: sizes and bounds of every action's parameters, concatenated
    :param boxes: the per-action Boxes as the env declares them (``()`` for the flat form)
    """

    form: str
    layout: HybridActionLayout
    boxes: tuple[spaces.Box, ...] = ()

    def to_env(self, k: int, x: np.ndarray) -> Any:
        """Write one flat action in the env's form.

        :param k: the discrete action
        :param x: the parameters of all actions, float32 of shape (P,), within the layout's bounds
        :return: ``(k, x)`` (flat), ``(k, (x_0, ..., x_{K-1}))`` (nested) or ``(k, x_0, ..., x_{m-1})`` (per_action),
            each ``x_i`` an array of its Box's shape and dtype, within that Box's own bounds
        """
        if self.form == FLAT:
            return int(k), x
        # Clipped again in the Box's own dtype: a float64 bound rounded to float32 may lie just outside it.
        parts = tuple(
            np.clip(x[self.layout.parameter_slice(i)].astype(box.dtype), box.low, box.high) for i, box in enumerate(self.boxes)
        )
        return (int(k), parts) if self.form == NESTED else (int(k), *parts)

    def to_flat(self, action: Any) -> FlatHybridAction:
        """Validate one action written in the env's form and return it flat, as ``(int, float32 array of shape (P,))``.

        :param action: the action in the env's form
        :raises HybridActionSpaceError: for a wrong structure, a k out of range, a wrong shape or NaN parameters
        """
        if self.form == FLAT:
            return check_hybrid_action(action, self.layout)
        n_parts = len(self.boxes)
        if self.form == NESTED:
            if not isinstance(action, (tuple, list)) or len(action) != 2 or not isinstance(action[1], (tuple, list)):
                raise HybridActionSpaceError(f"A nested hybrid action is (k, (x_0, ..., x_{n_parts - 1})), got {action!r}")
            k, parts = action[0], tuple(action[1])
            if len(parts) != n_parts:
                raise HybridActionSpaceError(f"A nested hybrid action holds {n_parts} parameter arrays, got {len(parts)}")
        else:
            if not isinstance(action, (tuple, list)) or len(action) != 1 + n_parts:
                raise HybridActionSpaceError(f"A per-action hybrid action is (k, x_0, ..., x_{n_parts - 1}), got {action!r}")
            k, parts = action[0], tuple(action[1:])
        arrays = []
        for i, (part, box) in enumerate(zip(parts, self.boxes, strict=True)):
            array = np.asarray(part, dtype=np.float32)
            if array.shape != box.shape:
                raise HybridActionSpaceError(f"The parameters of action {i} must have shape {box.shape}, got {array.shape}")
            arrays.append(array)
        x = np.concatenate(arrays) if arrays else np.zeros(0, dtype=np.float32)
        return check_hybrid_action((k, x), self.layout)


def hybrid_action_form(action_space: spaces.Space, parameter_sizes: Sequence[int] | None = None) -> HybridActionForm:
    """Validate a hybrid action space in any of the three forms and return its form, with the flat layout.

    :param action_space: the space to check
    :param parameter_sizes: the number of parameters owned by each discrete action. Flat form: ``None`` infers
        the equal split when the Box size is divisible by the number of discrete actions. Per-action forms: the
        Boxes give it; a value given here must agree with them
    :return: the form
    :raises HybridActionSpaceError: naming what is wrong
    """
    form, discrete, boxes = hybrid_action_parts(action_space)
    n_discrete = int(discrete.n)
    if form == FLAT:
        return HybridActionForm(FLAT, _flat_layout(n_discrete, boxes[0], parameter_sizes))
    sizes = tuple(int(box.shape[0]) for box in boxes) + (0,) * (n_discrete - len(boxes))
    if parameter_sizes is not None and tuple(int(s) for s in parameter_sizes) != sizes:
        raise HybridActionSpaceError(
            f"`{LAYOUT_ATTRIBUTE}`={tuple(parameter_sizes)} disagrees with the sizes {sizes} of the per-action Boxes of "
            f"{action_space!r}"
        )
    low = np.concatenate([box.low.astype(np.float32) for box in boxes])
    high = np.concatenate([box.high.astype(np.float32) for box in boxes])
    return HybridActionForm(form, HybridActionLayout(n_discrete=n_discrete, parameter_sizes=sizes, low=low, high=high), boxes)


def _flat_layout(n_discrete: int, box: spaces.Box, parameter_sizes: Sequence[int] | None) -> HybridActionLayout:
    n_parameters = int(box.shape[0])
    if parameter_sizes is None:
        if n_parameters % n_discrete != 0:
            raise HybridActionSpaceError(
                f"Cannot infer which of the {n_parameters} parameters belong to which of the {n_discrete} discrete "
                f"actions: declare the layout with the env attribute `{LAYOUT_ATTRIBUTE}` (one size per discrete "
                f"action), pass `{LAYOUT_ATTRIBUTE}=` to the algorithm, or write the action space with one Box per "
                "action, Tuple((Discrete(K), Tuple((Box_0, ..., Box_K-1))))"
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


def hybrid_action_layout(action_space: spaces.Space, parameter_sizes: Sequence[int] | None = None) -> HybridActionLayout:
    """Validate a hybrid action space (any of the three forms) and return its flat layout.

    :param action_space: the space to check
    :param parameter_sizes: the number of parameters owned by each discrete action; see :func:`hybrid_action_form`
    :return: the layout
    :raises HybridActionSpaceError: naming what is wrong
    """
    return hybrid_action_form(action_space, parameter_sizes).layout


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


def resolve_parameter_sizes(env: Any, parameter_sizes: Sequence[int] | None) -> Sequence[int] | None:
    """The layout an algorithm builds its action space with: the one passed to it, else the one the env declares.

    :param env: the algorithm's env (``None`` when loading without one)
    :param parameter_sizes: the layout passed to the algorithm, or ``None``
    :raises HybridActionSpaceError: when both are given and disagree
    """
    declared = declared_parameter_sizes(env)
    if parameter_sizes is not None and declared is not None and tuple(parameter_sizes) != declared:
        raise HybridActionSpaceError(
            f"`{LAYOUT_ATTRIBUTE}`={tuple(parameter_sizes)} was passed but the env declares {LAYOUT_ATTRIBUTE}={declared}"
        )
    return parameter_sizes if parameter_sizes is not None else declared


def check_hybrid_action(action: Any, layout: HybridActionLayout) -> FlatHybridAction:
    """Validate one flat ``(k, x)`` action and return it as ``(int, float32 array)``.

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


@dataclass(frozen=True, eq=False)
class HybridActionHeads:
    """The heads of a stochastic hybrid policy (HPPO): one or more categorical heads over the discrete part and one
    Gaussian over the scaled parameters, and the conversion of a sampled action to the env's form.

    Built by :func:`hybrid_action_heads` for the three forms of :class:`HybridActionForm` (one head of ``K`` choices,
    the parameters each discrete action owns given by the layout) and for ``Tuple((MultiDiscrete(nvec), Box(P)))``
    (one head per entry of ``nvec``, and the ``P`` parameters shared by all discrete choices: all of them enter every
    action's log-probability).

    :param discrete_sizes: the number of choices of each categorical head: ``(K,)``, or ``nvec``
    :param low: lower bounds of the parameters, shape (P,)
    :param high: upper bounds of the parameters, shape (P,)
    :param form: the action form (one Discrete head), or ``None`` for ``Tuple((MultiDiscrete, Box))``
    :param box: the parameter Box of a ``Tuple((MultiDiscrete, Box))`` space (``None`` otherwise)
    """

    discrete_sizes: tuple[int, ...]
    low: np.ndarray
    high: np.ndarray
    form: HybridActionForm | None = None
    box: spaces.Box | None = None

    @property
    def n_heads(self) -> int:
        """Number of categorical heads (1 for a Discrete part)."""
        return len(self.discrete_sizes)

    @property
    def n_parameters(self) -> int:
        """Total number P of continuous parameters."""
        return int(self.low.shape[0])

    @property
    def mask_size(self) -> int:
        """Length of an action mask: the sum of the heads' sizes (sb3-contrib's convention for MultiDiscrete)."""
        return int(sum(self.discrete_sizes))

    def parameter_owners(self) -> np.ndarray | None:
        """(K, P) float matrix, row k marking the parameters discrete action k owns (one head); ``None`` where every
        parameter belongs to every discrete choice (``MultiDiscrete``)."""
        return None if self.form is None else self.form.layout.parameter_mask()

    def scale(self, parameters: np.ndarray) -> np.ndarray:
        """Map parameters from ``[low, high]`` to ``[-1, 1]`` (any leading batch shape)."""
        return 2.0 * (parameters - self.low) / (self.high - self.low) - 1.0

    def unscale(self, scaled: np.ndarray) -> np.ndarray:
        """Map parameters from ``[-1, 1]`` back to ``[low, high]`` (any leading batch shape)."""
        return self.low + 0.5 * (scaled + 1.0) * (self.high - self.low)

    def to_env(self, discrete: np.ndarray, parameters: np.ndarray) -> Any:
        """Write one action in the env's form.

        :param discrete: the choice of each head, shape (n_heads,)
        :param parameters: all parameters in the env's units, float32 of shape (P,), within bounds
        """
        if self.form is not None:
            return self.form.to_env(int(discrete[0]), parameters)
        assert self.box is not None
        return np.asarray(discrete, dtype=np.int64), np.clip(parameters.astype(self.box.dtype), self.box.low, self.box.high)


def is_multi_discrete_hybrid(action_space: spaces.Space) -> bool:
    """Whether ``action_space`` is written ``Tuple((MultiDiscrete(nvec), Box))``.

    :param action_space: the space
    """
    return (
        isinstance(action_space, spaces.Tuple)
        and len(action_space.spaces) == 2
        and isinstance(action_space.spaces[0], spaces.MultiDiscrete)
    )


def hybrid_action_heads(action_space: spaces.Space, parameter_sizes: Sequence[int] | None = None) -> HybridActionHeads:
    """Validate a hybrid action space for a stochastic policy: any of the three forms, or
    ``Tuple((MultiDiscrete(nvec), Box(low, high, (P,))))``; return its heads.

    :param action_space: the space to check
    :param parameter_sizes: the layout (see :func:`hybrid_action_form`); not used with a ``MultiDiscrete`` part
    :raises HybridActionSpaceError: naming what is wrong
    """
    if is_multi_discrete_hybrid(action_space):
        multi, box = action_space.spaces  # type: ignore[attr-defined]
        if len(multi.nvec.shape) != 1:
            raise HybridActionSpaceError(f"The MultiDiscrete part must be one-dimensional, got nvec shape {multi.nvec.shape}")
        if np.any(multi.start != 0):
            raise HybridActionSpaceError(f"The MultiDiscrete part must start at 0, got start={multi.start}")
        if not isinstance(box, spaces.Box):
            raise HybridActionSpaceError(f"The second element of Tuple((MultiDiscrete, Box)) must be a Box, got {box!r}")
        box = _check_box(box, "The parameter Box", floating=False)
        if parameter_sizes is not None:
            raise HybridActionSpaceError(
                f"`{LAYOUT_ATTRIBUTE}` has no meaning for Tuple((MultiDiscrete, Box)): its parameters are shared by all"
                " choices"
            )
        return HybridActionHeads(
            tuple(int(n) for n in multi.nvec), box.low.astype(np.float32), box.high.astype(np.float32), None, box
        )
    form = hybrid_action_form(action_space, parameter_sizes)
    return HybridActionHeads((form.layout.n_discrete,), form.layout.low, form.layout.high, form)
