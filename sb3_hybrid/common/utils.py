"""Small numerical helpers shared by the hybrid algorithms."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch as th

from sb3_hybrid.common import fastpath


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
    episodes: float  # math.inf: the value stays at ``initial``

    def __call__(self, episode: int) -> float:
        if self.episodes <= 0:
            return self.final
        fraction = min(1.0, episode / self.episodes)
        return self.initial + fraction * (self.final - self.initial)


def episode_step_limit(env: Any) -> int | None:
    """The number of steps after which the (first) env of a VecEnv cuts its episodes, or ``None`` if it has none:
    the smaller of its ``spec.max_episode_steps`` (a Gymnasium TimeLimit) and an integer ``max_steps`` attribute
    (the peg envs truncate themselves after ``max_steps``). ``has_attr`` first: a SubprocVecEnv's worker dies on
    a ``get_attr`` of a missing attribute."""
    limits = []
    for name in ("spec", "max_steps"):
        if not env.has_attr(name):
            continue
        value = env.get_attr(name, indices=[0])[0]
        if name == "spec":
            value = getattr(value, "max_episode_steps", None)
        if isinstance(value, int) and not isinstance(value, bool) and value > 0:
            limits.append(value)
    return min(limits) if limits else None


@th.no_grad()
def soft_update(parameters: Sequence[th.Tensor], target_parameters: Sequence[th.Tensor], tau: float) -> None:
    """Polyak averaging ``target <- tau * source + (1 - tau) * target``, as SB3's ``polyak_update``.

    Each target is ``target.lerp_(source, tau)`` (one multi-tensor call for all on the fast path, see
    :mod:`sb3_hybrid.common.fastpath`).

    :param parameters: source tensors
    :param target_parameters: target tensors, updated in place (same order and shapes)
    :param tau: soft update coefficient in [0, 1]
    """
    if len(parameters) != len(target_parameters):
        raise ValueError(f"{len(parameters)} source tensors but {len(target_parameters)} targets")
    if parameters:
        fastpath.lerp_(target_parameters, parameters, tau)


@th.no_grad()
def clip_grad_norm_(gradients: Sequence[th.Tensor], max_norm: float) -> None:
    """Scale ``gradients`` in place so that their joint 2-norm is at most ``max_norm``: the coefficient of
    :func:`torch.nn.utils.clip_grad_norm_` (``max_norm / (norm + 1e-6)``, at most 1), without that function's
    grouping by device and dtype (three tensor calls on the fast path). All gradients must be on one device, with
    one dtype.

    :param gradients: the gradients (not the parameters), e.g. ``[p.grad for p in params if p.grad is not None]``
    :param max_norm: the largest norm kept
    """
    if gradients:
        norm = th.linalg.vector_norm(th.stack(fastpath.norms(gradients)))
        fastpath.mul_(gradients, (max_norm / (norm + 1e-6)).clamp_(max=1.0))
