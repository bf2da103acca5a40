"""Optimizer steps without ``torch.optim``'s per-call Python, where that changes nothing but the time.

At these network sizes a fused Adam step's kernel takes about as long as the Python around it in
``Optimizer.step`` (hook dispatch, the profiler's record, the per-parameter state walk of ``_init_group``, the
grouping by device and dtype). :func:`step_optimizer` calls the same kernel with the same arguments, so the new weights and
the optimizer's state are bit for bit those ``optimizer.step()`` gives, and anything it cannot vouch for goes
through ``optimizer.step()`` itself.
"""

from __future__ import annotations

import torch as th
from torch.optim import optimizer as _torch_optimizer


def _fused_adam_arguments(
    optimizer: th.optim.Optimizer,
) -> list[tuple[dict, list[th.Tensor], list[th.Tensor], list[dict]]] | None:
    """Per non-empty parameter group: the group, its tensors (every one with a gradient and an initialised state),
    their gradients and their states; ``None`` unless ``optimizer.step()`` would run exactly one fused Adam kernel
    call per group on them."""
    if type(optimizer) not in (th.optim.Adam, th.optim.AdamW):
        return None
    # Step hooks, and an instance-level step (a learning-rate scheduler counts the calls through one), need the call.
    if optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks or "step" in optimizer.__dict__:
        return None
    if _torch_optimizer._global_optimizer_pre_hooks or _torch_optimizer._global_optimizer_post_hooks:
        return None
    if getattr(optimizer, "grad_scale", None) is not None or getattr(optimizer, "found_inf", None) is not None:
        return None
    state = optimizer.state
    groups = []
    for group in optimizer.param_groups:
        if not group["fused"] or group["differentiable"] or group["amsgrad"] or isinstance(group["lr"], th.Tensor):
            return None
        params = group["params"]
        if not params:
            continue
        grads = [p.grad for p in params]
        states: list[dict] = [state.get(p) or {} for p in params]  # empty: lazy state not made yet
        # Missing gradients (a frozen or unused tensor), sparse ones, lazy state still to create, or several devices
        # or dtypes (torch groups those and calls the kernel once per group): torch's own step.
        if any(g is None or g.is_sparse for g in grads) or not all(states):
            return None
        if len({(p.device, p.dtype) for p in params}) != 1:
            return None
        groups.append((group, params, grads, states))
    return groups


_ONES: dict[tuple[th.device, th.dtype], th.Tensor] = {}


def _one(like: th.Tensor) -> th.Tensor:
    """A 0-dim 1 on ``like``'s device and of its dtype, made once."""
    key = (like.device, like.dtype)
    one = _ONES.get(key)
    if one is None:
        one = _ONES[key] = th.ones((), device=like.device, dtype=like.dtype)
    return one


@th.no_grad()
def step_optimizer(optimizer: th.optim.Optimizer) -> None:
    """``optimizer.step()``: for a fused torch Adam or AdamW (neither amsgrad, nor differentiable, nor hooked), whose
    tensors all have gradients and state, one fused kernel call per parameter group; else its own ``step()``.

    :param optimizer: the optimizer to step
    """
    groups = _fused_adam_arguments(optimizer)
    if groups is None:
        optimizer.step()
        return
    for group, params, grads, states in groups:
        steps = [s["step"] for s in states]
        beta1, beta2 = group["betas"]
        # += 1 with a one-element tensor: the same float additions as torch's ``_foreach_add_(steps, 1)``, without
        # wrapping the scalar into a tensor once per step counter
        th._foreach_add_(steps, [_one(steps[0])] * len(steps))
        # torch < 2.6 keeps AdamW a class of its own, without this key
        decoupled = group.get("decoupled_weight_decay", type(optimizer) is th.optim.AdamW)
        kernel = th._fused_adamw_ if decoupled else th._fused_adam_
        kernel(
            params,
            grads,
            [s["exp_avg"] for s in states],
            [s["exp_avg_sq"] for s in states],
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=float(beta1),
            beta2=float(beta2),
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=group["maximize"],
            grad_scale=None,
            found_inf=None,
        )


def zero_grad(optimizer: th.optim.Optimizer) -> None:
    """``optimizer.zero_grad()`` (gradients set to ``None``) without its profiler record: a plain loop for torch's
    Adam and AdamW, whose ``zero_grad`` is the base class's; any other optimizer's own ``zero_grad``.

    :param optimizer: the optimizer whose tensors' gradients to drop
    """
    if type(optimizer) not in (th.optim.Adam, th.optim.AdamW):
        optimizer.zero_grad()
        return
    for group in optimizer.param_groups:
        for p in group["params"]:
            p.grad = None
