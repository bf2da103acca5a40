"""Loading models saved by sb3-hybrid 0.1.0, which kept one module per Q-network: their weights and their Adam
moments are restacked into :class:`~sb3_hybrid.tsmpdqn.policies.MultiPassQEnsemble`'s layout."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch as th

from sb3_hybrid.tsmpdqn.policies import HybridCritic, HybridPolicy

__all__ = ["upgrade_critic_optimizer_state", "upgrade_policy_state_dict", "upgrade_saved_parameters"]


def upgrade_saved_parameters(params: dict[str, Any], policy: HybridPolicy) -> dict[str, Any]:
    """The saved tensors of a model (``"policy"``, ``"critic.optimizer"``, ...) as ``policy`` loads them: those of a
    0.1.0 model restacked, any other returned unchanged (a new dict; the given one is not modified).

    :param params: the state dicts a model zip holds, by name
    :param policy: the policy they are loaded into (its optimizers already built)
    """
    params = dict(params)
    if "policy" in params:
        params["policy"] = upgrade_policy_state_dict(params["policy"], policy)
    if "critic.optimizer" in params:
        params["critic.optimizer"] = upgrade_critic_optimizer_state(params["critic.optimizer"], policy.critic)
    return params


def upgrade_policy_state_dict(state_dict: dict[str, Any], policy: HybridPolicy) -> dict[str, Any]:
    """``state_dict`` (of ``policy``'s class) with the critics of a 0.1.0 model restacked; any other one unchanged.

    :param state_dict: a policy state dict, as ``model.save`` stores it
    :param policy: the policy it is for
    """
    prefixes = [prefix for prefix in ("critic.", "critic_target.") if f"{prefix}qf0.q_net.0.weight" in state_dict]
    if not prefixes:
        return state_dict
    upgraded = dict(state_dict)
    for prefix in prefixes:
        _upgrade_separate_q_networks(upgraded, prefix, policy.critic.n_critics, policy.critic.qf.features_dim)
    return upgraded


def _upgrade_separate_q_networks(state_dict: dict[str, Any], prefix: str, n_networks: int, features_dim: int) -> None:
    """Rewrite, in place, the critic under ``prefix`` of a state dict of sb3-hybrid 0.1.0 (one ``qf{i}.q_net`` module
    per network) to the stacked layers of :class:`~sb3_hybrid.tsmpdqn.policies.MultiPassQEnsemble`."""
    old = f"{prefix}qf0.q_net."
    layer_indices = sorted({int(key[len(old) :].split(".")[0]) for key in state_dict if key.startswith(old)})
    for layer, index in enumerate(layer_indices):
        weights = [state_dict.pop(f"{prefix}qf{i}.q_net.{index}.weight") for i in range(n_networks)]
        biases = [state_dict.pop(f"{prefix}qf{i}.q_net.{index}.bias") for i in range(n_networks)]
        stacked = th.stack([w.T for w in weights])
        if layer == 0:
            state_dict[f"{prefix}qf.state_weight"] = stacked[:, :features_dim].contiguous()
            state_dict[f"{prefix}qf.parameter_weight"] = stacked[:, features_dim:].contiguous()
        else:
            state_dict[f"{prefix}qf.weights.{layer - 1}"] = stacked.contiguous()
        state_dict[f"{prefix}qf.biases.{layer}"] = th.stack(biases).unsqueeze(1)


def upgrade_critic_optimizer_state(state_dict: dict[str, Any], critic: HybridCritic) -> dict[str, Any]:
    """A critic optimizer state dict of sb3-hybrid 0.1.0 (moments per separate Q-network tensor), stacked the way
    :class:`~sb3_hybrid.tsmpdqn.policies.MultiPassQEnsemble` stacks the weights; any other state dict is returned as it is."""
    qf = critic.qf
    n, n_layers = qf.n_networks, len(qf.biases)
    n_extractor = len(critic.optimizer.param_groups[0]["params"]) - len(list(qf.parameters()))
    old_ids = state_dict["param_groups"][0]["params"]
    if len(state_dict["param_groups"]) != 1 or len(old_ids) != n_extractor + 2 * n * n_layers:
        return state_dict
    old_state = state_dict["state"]

    def moments(layer: int, bias: bool) -> list[dict[str, Any]]:
        return [old_state.get(old_ids[n_extractor + i * 2 * n_layers + 2 * layer + int(bias)], {}) for i in range(n)]

    def stacked(entries: list[dict[str, Any]], transform: Callable[[th.Tensor], th.Tensor]) -> dict[str, Any]:
        if not all(entries):
            return {}
        out = {key: th.stack([transform(e[key]) for e in entries]) for key in entries[0] if key != "step"}
        return {"step": entries[0]["step"], **out}

    new_entries = [old_state.get(i, {}) for i in old_ids[:n_extractor]]
    first = stacked(moments(0, False), lambda t: t.T)
    new_entries += [
        {key: (v if key == "step" else v[:, : qf.features_dim].contiguous()) for key, v in first.items()},
        {key: (v if key == "step" else v[:, qf.features_dim :].contiguous()) for key, v in first.items()},
    ]
    new_entries += [stacked(moments(layer, False), lambda t: t.T.contiguous()) for layer in range(1, n_layers)]
    new_entries += [stacked(moments(layer, True), lambda t: t.unsqueeze(0)) for layer in range(n_layers)]
    group = {**state_dict["param_groups"][0], "params": list(range(len(new_entries)))}
    return {"state": {i: e for i, e in enumerate(new_entries) if e}, "param_groups": [group]}
