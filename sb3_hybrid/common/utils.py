"""Small numerical helpers shared by the hybrid algorithms."""

from __future__ import annotations

from collections.abc import Sequence

import torch as th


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
