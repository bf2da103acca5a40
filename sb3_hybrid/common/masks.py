"""Invalid-action masks over the discrete part of a hybrid action, in sb3-contrib's convention.

An env that defines ``action_masks()`` returns a boolean array over its ``K`` discrete actions (for a
``MultiDiscrete`` part: the masks of every head, concatenated), ``True`` where the action may be taken. The
method is read through Gymnasium wrappers (``get_wrapper_attr``) and SB3 VecEnvs (``env_method``), exactly as
sb3-contrib's :func:`~sb3_contrib.common.maskable.utils.get_action_masks` reads it, so an env that works with
MaskablePPO works here, and sb3-contrib's ``ActionMasker`` wrapper may supply the method.

The mask of the state an episode ended in cannot be read from a VecEnv after its automatic reset: an env may put it
into the step's info as ``info["action_mask"]`` (Gymnasium's own convention, e.g. ``Taxi-v3``), which the off-policy
algorithms then store as the next state's mask of that transition.

Nothing here imports sb3-contrib: masking needs no extra package.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

#: the env method that gives the masks (sb3-contrib's name)
ACTION_MASKS_METHOD = "action_masks"

#: the info key that may hold the mask of the state a step ended in (read at the end of an episode)
INFO_MASK_KEY = "action_mask"


class InvalidActionMaskError(ValueError):
    """An action mask has the wrong shape or leaves no valid action."""


def is_masking_supported(env: Any) -> bool:
    """Whether ``env`` (a Gymnasium env, possibly wrapped, or an SB3 VecEnv) defines ``action_masks()``.

    :param env: the env; ``None`` gives ``False``
    """
    if env is None:
        return False
    if isinstance(env, VecEnv):
        return bool(env.has_attr(ACTION_MASKS_METHOD))
    try:
        env.get_wrapper_attr(ACTION_MASKS_METHOD) if hasattr(env, "get_wrapper_attr") else getattr(env, ACTION_MASKS_METHOD)
    except AttributeError:
        return False
    return True


def get_action_masks(env: Any) -> np.ndarray:
    """The masks of the env's current state(s): ``(n_envs, mask_size)`` for a VecEnv, ``(mask_size,)`` otherwise.

    :param env: a Gymnasium env (possibly wrapped) or an SB3 VecEnv that defines ``action_masks()``
    """
    if isinstance(env, VecEnv):
        return np.stack([np.asarray(m, dtype=bool) for m in env.env_method(ACTION_MASKS_METHOD)])
    method = (
        env.get_wrapper_attr(ACTION_MASKS_METHOD) if hasattr(env, "get_wrapper_attr") else getattr(env, ACTION_MASKS_METHOD)
    )
    return np.asarray(method(), dtype=bool)


def check_action_masks(masks: Any, head_sizes: tuple[int, ...], n_rows: int | None = None) -> np.ndarray:
    """Validate masks and return them as a bool array ``(n, sum(head_sizes))``.

    :param masks: one mask or a batch of masks (any array-like of bools)
    :param head_sizes: the number of choices of each discrete head (``(K,)`` for a Discrete part)
    :param n_rows: the number of masks expected (the batch size), or ``None`` for any; a single mask is broadcast
    :raises InvalidActionMaskError: for a wrong shape, or a mask (of any head) that is all False
    """
    size = int(sum(head_sizes))
    array = np.asarray(masks, dtype=bool)
    if array.ndim == 1:
        array = array.reshape(1, -1)
        if n_rows is not None and n_rows > 1:
            array = np.repeat(array, n_rows, axis=0)
    if array.ndim != 2 or array.shape[1] != size:
        raise InvalidActionMaskError(
            f"An action mask must hold {size} booleans (one per discrete choice), or a batch of them; got shape {array.shape}"
        )
    if n_rows is not None and array.shape[0] != n_rows:
        raise InvalidActionMaskError(f"Expected {n_rows} action masks (one per observation), got {array.shape[0]}")
    start = 0
    for head, n in enumerate(head_sizes):
        empty = ~array[:, start : start + n].any(axis=1)
        if empty.any():
            where = f" of discrete head {head}" if len(head_sizes) > 1 else ""
            raise InvalidActionMaskError(
                f"The action mask{where} of observation {int(np.flatnonzero(empty)[0])} is all False: no discrete action "
                "is valid in that state, and a hybrid action needs one (fix the env's action_masks())"
            )
        start += n
    return array
