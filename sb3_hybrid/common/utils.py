"""Small numerical helpers shared by the hybrid algorithms."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch as th


@dataclass(frozen=True)
class EpisodeLinearSchedule:
    """A value that moves linearly from ``initial`` to ``final`` over ``episodes`` episodes, then stays at ``final``:
    TS-MP-DQN's smoothing sigma, which decays over trajectories, not over the progress of a ``learn`` call.

    :param initial: the value at episode 0
    :param final: the value from episode ``episodes`` on (from the start when ``episodes <= 0``)
    :param episodes: the length of the decay, in episodes
    """

    initial: float
    final: float
    episodes: int

    def __call__(self, episode: int) -> float:
        if self.episodes <= 0:
            return self.final
        fraction = min(1.0, episode / self.episodes)
        return self.initial + fraction * (self.final - self.initial)


@th.no_grad()
def soft_update(parameters: Sequence[th.Tensor], target_parameters: Sequence[th.Tensor], tau: float) -> None:
    """Polyak averaging ``target <- tau * source + (1 - tau) * target``, as SB3's ``polyak_update``.

    One fused call over all tensors instead of two per tensor: at these network sizes the per-tensor calls
    cost as much as the arithmetic.

    :param parameters: source tensors
    :param target_parameters: target tensors, updated in place (same order and shapes)
    :param tau: soft update coefficient in [0, 1]
    """
    if len(parameters) != len(target_parameters):
        raise ValueError(f"{len(parameters)} source tensors but {len(target_parameters)} targets")
    if parameters:
        th._foreach_lerp_(list(target_parameters), list(parameters), tau)


@th.no_grad()
def clip_grad_norm_(gradients: Sequence[th.Tensor], max_norm: float) -> None:
    """Scale ``gradients`` in place so that their joint 2-norm is at most ``max_norm``: the coefficient of
    :func:`torch.nn.utils.clip_grad_norm_` (``max_norm / (norm + 1e-6)``, at most 1), in three tensor calls
    instead of that function's per-call grouping by device and dtype, which costs as much as a small network's
    norm. All gradients must be on one device, with one dtype.

    :param gradients: the gradients (not the parameters), e.g. ``[p.grad for p in params if p.grad is not None]``
    :param max_norm: the largest norm kept
    """
    if gradients:
        norm = th.linalg.vector_norm(th.stack(th._foreach_norm(list(gradients))))
        th._foreach_mul_(list(gradients), (max_norm / (norm + 1e-6)).clamp_(max=1.0))
