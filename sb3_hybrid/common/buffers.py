"""Replay buffers for hybrid actions, built on SB3's own buffers.

Each transition stores its action as one float row ``[k, x_1 ... x_P]`` with the parameters scaled to
``[-1, 1]``, whichever of the three forms the env writes its action space in (see
:mod:`sb3_hybrid.common.spaces`): the row holds the flat parameters of all K actions. Seen from SB3 that row
is an ordinary Box action of shape ``(1 + P,)``, so the plain, n-step, Dict-observation and HER buffers (and
their pickled save/load) work unchanged: the classes here only translate the hybrid ``Tuple`` action space
into that Box before handing over to SB3.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, NStepReplayBuffer, ReplayBuffer
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hybrid.common.spaces import hybrid_action_parts


def buffer_action_space(action_space: spaces.Space) -> spaces.Box:
    """The Box that a stored row ``[k, x scaled to [-1, 1]]`` lives in, for a hybrid action space.

    :param action_space: a hybrid action space in any of the three forms (flat ``Tuple((Discrete(K), Box(P)))``,
        nested or per-action Boxes): the row holds all P parameters either way
    """
    if isinstance(action_space, spaces.Box):  # already converted, e.g. a buffer re-created from its own space
        return action_space
    _, discrete, boxes = hybrid_action_parts(action_space)
    n_parameters = sum(int(box.shape[0]) for box in boxes)
    low = np.concatenate([[0.0], -np.ones(n_parameters)]).astype(np.float32)
    high = np.concatenate([[int(discrete.n) - 1.0], np.ones(n_parameters)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def encode_buffer_actions(discrete: np.ndarray, scaled_parameters: np.ndarray) -> np.ndarray:
    """Stack discrete actions (n,) and scaled parameters (n, P) into buffer rows (n, 1 + P)."""
    discrete = np.asarray(discrete, dtype=np.float32).reshape(-1, 1)
    return np.concatenate([discrete, np.asarray(scaled_parameters, dtype=np.float32).reshape(len(discrete), -1)], axis=1)


def split_buffer_actions(actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """Split sampled buffer rows (B, 1 + P) into discrete actions (B,) as long and scaled parameters (B, P)."""
    return actions[:, 0].round().long(), actions[:, 1:]


class _HybridActionMixin:
    """Replaces the hybrid action space by its buffer-row Box before SB3's buffer sees it."""

    def __init__(
        self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space, *args: Any, **kwargs: Any
    ):
        super().__init__(buffer_size, observation_space, buffer_action_space(action_space), *args, **kwargs)  # type: ignore[call-arg]


class HybridReplayBuffer(_HybridActionMixin, ReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` for hybrid actions (same arguments)."""


class HybridNStepReplayBuffer(_HybridActionMixin, NStepReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.NStepReplayBuffer` for hybrid actions (same arguments)."""


class HybridDictReplayBuffer(_HybridActionMixin, DictReplayBuffer):
    """SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` for hybrid actions (same arguments)."""


class HybridHerReplayBuffer(_HybridActionMixin, HerReplayBuffer):
    """SB3's :class:`~stable_baselines3.her.HerReplayBuffer` for hybrid actions (same arguments)."""


#: SB3 buffer class -> its hybrid counterpart, so users may name either
HYBRID_BUFFER_CLASSES: dict[type[ReplayBuffer], type[ReplayBuffer]] = {
    ReplayBuffer: HybridReplayBuffer,
    NStepReplayBuffer: HybridNStepReplayBuffer,
    DictReplayBuffer: HybridDictReplayBuffer,
    HerReplayBuffer: HybridHerReplayBuffer,
}


def hybrid_buffer_class(replay_buffer_class: type[ReplayBuffer]) -> type[ReplayBuffer]:
    """Return the hybrid-action version of an SB3 replay buffer class.

    :param replay_buffer_class: an SB3 buffer class, or a class already built on ``_HybridActionMixin``
    :raises ValueError: for a buffer class that cannot store hybrid actions
    """
    if issubclass(replay_buffer_class, _HybridActionMixin):
        return replay_buffer_class
    if replay_buffer_class in HYBRID_BUFFER_CLASSES:
        return HYBRID_BUFFER_CLASSES[replay_buffer_class]
    raise ValueError(
        f"{replay_buffer_class.__name__} cannot store hybrid actions: use one of "
        f"{', '.join(c.__name__ for c in HYBRID_BUFFER_CLASSES)} (or their Hybrid* versions in sb3_hybrid.common.buffers), "
        "or subclass sb3_hybrid.common.buffers.HybridReplayBuffer"
    )
