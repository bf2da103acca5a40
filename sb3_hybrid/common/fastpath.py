"""The one home of sb3-hybrid's speed code: hand-written passes, direct optimizer kernel calls, private torch names.

At the paper's network sizes a gradient step costs its number of tensor calls and their Python dispatch more than
its arithmetic. The functions here compute what autograd, ``torch.optim`` and ``torch.nn.utils`` compute, in fewer
calls, and with the same kernels where they can (then the numbers are bit for bit the same):

- the actor loss's forward and backward through a plain MLP (:func:`mlp_forward_saving`, :func:`mlp_backward_saved`);
- the Q regression's and the actor's dQ/dx passes through a stacked Q ensemble (:func:`ensemble_regression_backward`,
  :func:`ensemble_q1_parameter_gradient`), optionally through :func:`torch.compile` (:func:`compile_ensemble_passes`);
- one fused Adam / AdamW kernel call per parameter group instead of ``optimizer.step()`` (:func:`optimizer_step`,
  :func:`zero_grad`);
- multi-tensor ("foreach") kernels for soft updates and gradient clipping (:func:`lerp_`, :func:`norms`, :func:`mul_`).

They rely on torch internals (private attributes and kernels), so they run only where they were checked:

- **On by default** only for the torch releases in :data:`VERIFIED_TORCH_RELEASES` (the one CI installs); on any
  other release every function here takes the public route (autograd, ``optimizer.step()``, one public tensor call
  per tensor), which exists since torch 2.3, the oldest release ``pyproject.toml`` admits.
- **Forced off** with the environment variable ``SB3_HYBRID_FASTPATH=0`` (read at import) or
  ``sb3_hybrid.common.fastpath.set_enabled(False)`` at run time; ``SB3_HYBRID_FASTPATH=1`` or ``set_enabled(True)``
  forces it on for an unverified release (run ``tests/test_fastpath.py`` there first); ``set_enabled(None)``
  returns to the default. A single actor opts out with ``actor.allow_manual_gradients = False``.

Both routes give the same numbers on CPU (``tests/test_fastpath.py``, ``tests/test_policies.py``; P-DQN's dQ/dx up to
the last bit, see there); the fast one is faster.
"""

from __future__ import annotations

import contextlib
import os
import weakref
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, Protocol

import torch as th
from torch import nn
from torch.optim import optimizer as _torch_optimizer

__all__ = [
    "ENV_VAR",
    "VERIFIED_TORCH_RELEASES",
    "compile_ensemble_passes",
    "disabled",
    "ensemble_passes_apply",
    "ensemble_q1_parameter_gradient",
    "ensemble_regression_backward",
    "inplace_activation",
    "is_enabled",
    "lerp_",
    "mlp_backward_saved",
    "mlp_forward_saving",
    "mlp_passes_apply",
    "mul_",
    "norms",
    "optimizer_step",
    "parameter_list",
    "set_enabled",
    "zero_grad",
]

#: ``(major, minor)`` torch releases on which the fast path was checked against the public route
VERIFIED_TORCH_RELEASES: frozenset[tuple[int, int]] = frozenset({(2, 13)})
#: environment variable: ``0`` forces the fast path off, ``1`` forces it on
ENV_VAR = "SB3_HYBRID_FASTPATH"


def _torch_release() -> tuple[int, int]:
    major, minor = str(th.__version__).split("+")[0].split(".")[:2]
    return int(major), int(minor)


def _default() -> bool:
    setting = os.environ.get(ENV_VAR, "").strip().lower()
    if setting in ("0", "false", "off", "no"):
        return False
    if setting in ("1", "true", "on", "yes"):
        return True
    return _torch_release() in VERIFIED_TORCH_RELEASES


_enabled = _default()


def is_enabled() -> bool:
    """Whether the fast path is on (see the module docstring for when it is)."""
    return _enabled


def set_enabled(enabled: bool | None) -> None:
    """Turn the fast path on or off for the whole process; ``None`` returns to the default (the environment
    variable, else on for a verified torch release).

    :param enabled: the new setting
    """
    global _enabled
    _enabled = _default() if enabled is None else bool(enabled)


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """A context in which the fast path is off (the previous setting is restored on exit)."""
    previous = _enabled
    set_enabled(False)
    try:
        yield
    finally:
        set_enabled(previous)


# --- Plain MLPs (the actor) ------------------------------------------------------------------------------------


def _relu_backward(grad: th.Tensor, output: th.Tensor) -> th.Tensor:
    # ReLU's output is positive exactly where its input is, so the output decides the mask as the input would.
    return th.ops.aten.threshold_backward(grad, output, 0.0)


def _tanh_backward(grad: th.Tensor, output: th.Tensor) -> th.Tensor:
    return th.ops.aten.tanh_backward(grad, output)


#: activations whose derivative is a function of their output, with that backward
_ACTIVATION_BACKWARD: dict[type[nn.Module], Callable[[th.Tensor, th.Tensor], th.Tensor]] = {
    nn.ReLU: _relu_backward,
    nn.Tanh: _tanh_backward,
}
#: their forward, in place (the hand-written passes run outside autograd and own their intermediate tensors)
_ACTIVATION_FORWARD_INPLACE: dict[type[nn.Module], Callable[[th.Tensor], th.Tensor]] = {nn.ReLU: th.relu_, nn.Tanh: th.tanh_}


def _has_hooks(module: nn.Module) -> bool:
    return bool(module._forward_hooks or module._forward_pre_hooks or module._backward_hooks)


def _is_plain_mlp(network: nn.Module | None) -> bool:
    """Whether ``network`` is an ``nn.Sequential`` of biased ``nn.Linear`` layers (not subclasses: a parametrized
    layer is one) and activations whose backward is written out here, none with hooks, starting with a layer (the
    activations run in place, on what a layer made, never on the input)."""
    if not isinstance(network, nn.Sequential) or type(network) is not nn.Sequential:
        return False
    if network._forward_hooks or network._forward_pre_hooks:
        return False
    modules = list(network._modules.values())
    return bool(modules) and type(modules[0]) is nn.Linear and all(
        ((type(module) is nn.Linear and module._parameters.get("bias") is not None) or type(module) in _ACTIVATION_BACKWARD)
        and not _has_hooks(module)
        for module in modules
    )


def mlp_passes_apply(owner: nn.Module, name: str, input_parameters: Iterable[th.Tensor]) -> bool:
    """Whether :func:`mlp_forward_saving` and :func:`mlp_backward_saved` stand for the forward and backward of the
    submodule ``name`` of ``owner`` now: the fast path is on, ``owner`` has no hooks, the submodule is a plain MLP
    (:func:`_is_plain_mlp`) and none of ``input_parameters`` (what computes the MLP's input) is trained. Cheap enough
    to check at each use, so that a network changed after construction (a parametrization, a hook) takes autograd.

    :param owner: the module holding the MLP
    :param name: the MLP's attribute name in ``owner``
    :param input_parameters: the tensors of whatever computes the MLP's input (a features extractor)
    """
    return (
        _enabled
        and not _has_hooks(owner)
        and _is_plain_mlp(owner._modules.get(name))
        and not any(p.requires_grad for p in input_parameters)
    )


@th.no_grad()
def mlp_forward_saving(mlp: nn.Sequential, inputs: th.Tensor) -> tuple[th.Tensor, list[th.Tensor]]:
    """The output of ``mlp`` on ``inputs`` (the same addmm calls as ``nn.Linear``'s, without a module call per layer),
    and what :func:`mlp_backward_saved` needs: each layer's input and each activation's output, in order.
    Only where :func:`mlp_passes_apply` holds.

    :param mlp: a plain MLP
    :param inputs: its input (B, in)
    """
    hidden = inputs
    saved = []
    for module in mlp._modules.values():
        if isinstance(module, nn.Linear):
            saved.append(hidden)
            hidden = th.addmm(module.bias, hidden, module.weight.t())
        else:
            hidden = _ACTIVATION_FORWARD_INPLACE[type(module)](hidden)
            saved.append(hidden)
    return hidden, saved


@th.no_grad()
def mlp_backward_saved(mlp: nn.Sequential, saved: list[th.Tensor], output_grad: th.Tensor) -> None:
    """Backpropagate ``output_grad``, a gradient w.r.t. the output of :func:`mlp_forward_saving`, into the weights of
    ``mlp``: added to each trainable weight's ``.grad`` as ``output.backward(output_grad)`` would add it (with the
    same matmuls as autograd's, so the same numbers). No gradient goes to the MLP's input.

    :param mlp: the MLP of that forward
    :param saved: what :func:`mlp_forward_saving` returned with that output
    :param output_grad: the gradient of the loss w.r.t. the output
    """
    grad = output_grad
    modules = list(mlp._modules.values())
    for index in reversed(range(len(modules))):
        module, tensor = modules[index], saved[index]
        if isinstance(module, nn.Linear):
            if module.weight.requires_grad:  # as autograd: a frozen weight gets no gradient
                _accumulate_grad(module.weight, th.mm(grad.t(), tensor))
            if module.bias.requires_grad:
                _accumulate_grad(module.bias, grad.sum(dim=0))
            if index > 0:
                grad = th.mm(grad, module.weight)
        else:
            grad = _ACTIVATION_BACKWARD[type(module)](grad, tensor)


def _accumulate_grad(parameter: th.Tensor, gradient: th.Tensor) -> None:
    """Add ``gradient`` to ``parameter.grad``, as a backward pass does (``None`` counts as zero)."""
    if parameter.grad is None:
        parameter.grad = gradient
    else:
        parameter.grad += gradient


def inplace_activation(activation: nn.Module) -> Callable[[th.Tensor], th.Tensor]:
    """``activation`` itself, or, on the fast path and outside autograd, the in-place version of a known one (the
    same numbers, without a new tensor per layer).

    :param activation: an activation module
    """
    if _enabled and not th.is_grad_enabled():
        return _ACTIVATION_FORWARD_INPLACE.get(type(activation), activation)
    return activation


def parameter_list(parameters: nn.ParameterList) -> list[th.Tensor]:
    """The tensors of ``parameters``, read from its own dict on the fast path (indexing or iterating a ParameterList
    costs microseconds per element).

    :param parameters: the list
    """
    if _enabled:
        return list(parameters._parameters.values())  # type: ignore[arg-type]
    return list(parameters)


# --- Stacked Q ensembles (the Q-networks) ----------------------------------------------------------------------


class QEnsemble(Protocol):
    """What the ensemble passes read of :class:`sb3_hybrid.tsmpdqn.policies.MultiPassQEnsemble`."""

    @property
    def state_weight(self) -> th.Tensor: ...
    @property
    def parameter_weight(self) -> th.Tensor: ...
    @property
    def weights(self) -> nn.ParameterList: ...
    @property
    def biases(self) -> nn.ParameterList: ...
    @property
    def activation(self) -> nn.Module: ...
    @property
    def mask(self) -> th.Tensor: ...
    @property
    def multi_pass(self) -> bool: ...
    @property
    def n_networks(self) -> int: ...
    @property
    def n_discrete(self) -> int: ...


def ensemble_passes_apply(qf: QEnsemble) -> bool:
    """Whether the hand-written ensemble passes can run: the fast path is on and the activation's derivative is
    known from its output.

    :param qf: the ensemble
    """
    return _enabled and type(qf.activation) in _ACTIVATION_BACKWARD


def _forward_saving(qf: QEnsemble, first: th.Tensor, networks: int | None) -> tuple[th.Tensor, list[th.Tensor]]:
    """The first layer's output through the other layers, keeping each activation for the backward pass."""
    activate = _ACTIVATION_FORWARD_INPLACE[type(qf.activation)]
    activations, hidden = [], first
    for weight, bias in zip(parameter_list(qf.weights), parameter_list(qf.biases)[1:], strict=True):
        if networks is not None:
            weight, bias = weight[:networks], bias[:networks]
        hidden = activate(hidden)
        activations.append(hidden)
        hidden = th.baddbmm(bias, hidden, weight)
    return hidden, activations


def _backward_saving(
    qf: QEnsemble, grad: th.Tensor, activations: list[th.Tensor], networks: int | None, weight_grads: list[th.Tensor] | None
) -> th.Tensor:
    """From the gradient of the output to that of the first layer's output; appends (weight, bias) gradients,
    last layer first, to ``weight_grads`` unless it is ``None``."""
    activation_backward = _ACTIVATION_BACKWARD[type(qf.activation)]
    weights = parameter_list(qf.weights)
    for index in reversed(range(len(activations))):
        weight, hidden = weights[index], activations[index]
        if networks is not None:
            weight = weight[:networks]
        if weight_grads is not None:
            weight_grads += [th.bmm(hidden.transpose(1, 2), grad), grad.sum(dim=1, keepdim=True)]
        grad = activation_backward(th.bmm(grad, weight.transpose(1, 2)), hidden)
    return grad


def _regression_gradients(
    qf: QEnsemble, features: th.Tensor, parameters: th.Tensor, discrete: th.Tensor, target: th.Tensor, feature_grad: bool
) -> tuple[th.Tensor, th.Tensor, list[th.Tensor], th.Tensor | None]:
    n, b = qf.n_networks, features.shape[0]
    inputs = parameters * qf.mask[discrete] if qf.multi_pass else parameters
    first = th.baddbmm(parameter_list(qf.biases)[0], features.expand(n, *features.shape), qf.state_weight)
    first += th.matmul(inputs, qf.parameter_weight)
    out, activations = _forward_saving(qf, first, None)  # (n, B, K)
    index = discrete.view(1, -1, 1).expand(n, -1, 1)
    taken = out.gather(2, index)
    difference = taken - target
    loss = difference.square().mean(dim=(1, 2)).sum()
    grad = th.zeros_like(out).scatter_(2, index, difference * (2.0 / b))
    grads: list[th.Tensor] = []
    grad = _backward_saving(qf, grad, activations, None, grads)
    grads += [th.matmul(features.T, grad), th.matmul(inputs.T, grad), grad.sum(dim=1, keepdim=True)]
    features_grad = th.matmul(grad, qf.state_weight.transpose(1, 2)).sum(dim=0) if feature_grad else None
    return loss, taken[0].mean(), grads, features_grad


def _q1_parameter_gradient(qf: QEnsemble, features: th.Tensor, parameters: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    k, b = qf.n_discrete, features.shape[0]
    shared = th.baddbmm(parameter_list(qf.biases)[0][:1], features.unsqueeze(0), qf.state_weight[:1])  # (1, B, H)
    if qf.multi_pass:
        own = (parameters.unsqueeze(0) * qf.mask.unsqueeze(1)).view(1, k * b, -1)
        first = (th.matmul(own, qf.parameter_weight[:1]).view(1, k, b, -1) + shared.unsqueeze(1)).view(1, k * b, -1)
    else:
        first = shared + th.matmul(parameters, qf.parameter_weight[:1])
    out, activations = _forward_saving(qf, first, 1)
    if qf.multi_pass:
        value = out.view(1, k, b, k).diagonal(dim1=1, dim2=3).sum() / b
        grad = th.zeros_like(out)
        grad.view(1, k, b, k).diagonal(dim1=1, dim2=3).fill_(1.0 / b)  # output k of pass k, for every row
    else:
        value = out.sum() / b
        grad = th.full_like(out, 1.0 / b)
    grad = _backward_saving(qf, grad, activations, 1, None)
    parameter_grad = th.bmm(grad, qf.parameter_weight[:1].transpose(1, 2))
    if qf.multi_pass:  # pass k's gradient reaches only the parameters action k owns
        parameter_grad = (parameter_grad.view(k, b, -1) * qf.mask.unsqueeze(1)).sum(dim=0)
        return value, parameter_grad
    return value, parameter_grad[0]


#: the ensembles' compiled passes; weak keys, so that a copy or a pickle of an ensemble carries none
_COMPILED: weakref.WeakKeyDictionary[Any, dict[str, Callable[..., Any]]] = weakref.WeakKeyDictionary()


def compile_ensemble_passes(qf: QEnsemble) -> None:
    """Run ``qf``'s hand-written passes through :func:`torch.compile` from now on (the first calls compile them);
    nothing where they do not apply.

    :param qf: the ensemble
    """
    if ensemble_passes_apply(qf):
        _COMPILED[qf] = {"regression": th.compile(_regression_gradients), "q1_gradient": th.compile(_q1_parameter_gradient)}


@th.no_grad()
def ensemble_regression_backward(
    qf: QEnsemble, features: th.Tensor, parameters: th.Tensor, discrete: th.Tensor, target: th.Tensor
) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
    """The Q regression ``sum_i mean_b (Q_i(s_b, k_b, x_b) - y_b)^2``: its value, and its gradient added to each
    parameter's ``.grad``; only the pass of the taken action, as ``qf.forward_taken``. Only where
    :func:`ensemble_passes_apply` holds.

    :param qf: the ensemble
    :param features: state features (B, F)
    :param parameters: joint scaled parameters (B, P)
    :param discrete: the discrete actions taken (B,), long
    :param target: the regression target (B, 1)
    :return: the loss, the mean of Q_1 over the batch, and the gradient of the loss w.r.t. ``features``
        (summed over the networks) or ``None`` when ``features`` does not require one
    """
    passes = _COMPILED.get(qf, {}).get("regression", _regression_gradients)
    loss, mean_q, grads, feature_grad = passes(qf, features, parameters, discrete, target, features.requires_grad)
    # ``grads`` runs from the last layer down; match it to the parameters in the same order.
    biases = parameter_list(qf.biases)
    owners = [p for pair in zip(reversed(parameter_list(qf.weights)), reversed(biases[1:]), strict=True) for p in pair]
    owners += [qf.state_weight, qf.parameter_weight, biases[0]]
    for param, value in zip(owners, grads, strict=True):
        _accumulate_grad(param, value)
    return loss, mean_q, feature_grad


@th.no_grad()
def ensemble_q1_parameter_gradient(qf: QEnsemble, features: th.Tensor, parameters: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """``mean_b sum_k Q_1(s_b, k, x_k,b)`` (what the actor maximises) and its gradient w.r.t. the parameters (B, P),
    without touching the ensemble's ``.grad``. Only where :func:`ensemble_passes_apply` holds.

    :param qf: the ensemble
    :param features: state features (B, F)
    :param parameters: joint scaled parameters (B, P)
    """
    return _COMPILED.get(qf, {}).get("q1_gradient", _q1_parameter_gradient)(qf, features, parameters)


# --- Multi-tensor kernels ---------------------------------------------------------------------------------------


def lerp_(targets: Sequence[th.Tensor], sources: Sequence[th.Tensor], weight: float) -> None:
    """``target.lerp_(source, weight)`` for each pair, in one multi-tensor call on the fast path.

    :param targets: tensors updated in place
    :param sources: tensors of the same shapes
    :param weight: interpolation weight
    """
    if _enabled:
        th._foreach_lerp_(list(targets), list(sources), weight)
        return
    for target, source in zip(targets, sources, strict=True):
        target.lerp_(source, weight)


def norms(tensors: Sequence[th.Tensor]) -> list[th.Tensor]:
    """The 2-norm of each tensor, as :func:`torch.linalg.vector_norm` computes it, in one call on the fast path.

    :param tensors: the tensors
    """
    if _enabled:
        return list(th._foreach_norm(list(tensors)))
    return [th.linalg.vector_norm(t) for t in tensors]


def mul_(tensors: Sequence[th.Tensor], factors: th.Tensor | Sequence[th.Tensor]) -> None:
    """Multiply each tensor in place by ``factors`` (one tensor for all, or one per tensor), in one call on the fast
    path.

    :param tensors: tensors updated in place
    :param factors: a tensor, or a sequence of tensors of the same length as ``tensors``
    """
    if _enabled:
        th._foreach_mul_(list(tensors), factors if isinstance(factors, th.Tensor) else list(factors))
        return
    per_tensor = [factors] * len(tensors) if isinstance(factors, th.Tensor) else factors
    for tensor, factor in zip(tensors, per_tensor, strict=True):
        tensor.mul_(factor)


# --- Optimizer steps ------------------------------------------------------------------------------------------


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
def optimizer_step(optimizer: th.optim.Optimizer) -> None:
    """``optimizer.step()``. On the fast path, for a fused torch Adam or AdamW (neither amsgrad, nor differentiable,
    nor hooked) whose tensors all have gradients and state: one fused kernel call per parameter group with the
    arguments ``step()`` would pass, without its per-call Python (hooks, profiler record, state walk, grouping).

    :param optimizer: the optimizer to step
    """
    groups = _fused_adam_arguments(optimizer) if _enabled else None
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
    """``optimizer.zero_grad()`` (gradients set to ``None``); on the fast path, for torch's Adam and AdamW (whose
    ``zero_grad`` is the base class's), a plain loop without its profiler record.

    :param optimizer: the optimizer whose tensors' gradients to drop
    """
    if not _enabled or type(optimizer) not in (th.optim.Adam, th.optim.AdamW):
        optimizer.zero_grad()
        return
    for group in optimizer.param_groups:
        for p in group["params"]:
            p.grad = None
