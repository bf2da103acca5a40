"""The networks and the policy of TS-MP-DQN (and of its MP-DQN and P-DQN configurations).

All parameters are handled in the scaled space ``[-1, 1]`` inside the networks, as the flat vector of all K
actions' parameters; :meth:`HybridPolicy.predict_flat` unscales them to the env's ``[low, high]``, and ``predict``
writes the action in the env's own form (flat, nested or per-action Boxes, see :mod:`sb3_hybrid.common.spaces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    create_mlp,
    get_actor_critic_arch,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import __version__ as torch_version
from torch import nn

from sb3_hybrid.common import fastpath
from sb3_hybrid.common.prediction import HybridBasePolicy
from sb3_hybrid.common.spaces import (
    LAYOUT_ATTRIBUTE,
    FlatHybridAction,
    HybridActionForm,
    HybridActionLayout,
    HybridActionSpaceError,
    hybrid_action_form,
)
from sb3_hybrid.common.utils import clip_grad_norm_

#: how the actor keeps parameters inside their bounds
PARAMETER_BOUNDINGS = ("tanh", "inverting_gradients")


class ParameterActor(BasePolicy):
    """The actor mu(s): the parameters of ALL K discrete actions at once, scaled to [-1, 1].

    Paper: Xiong et al., "Parametrized Deep Q-Networks Learning" (2018), https://arxiv.org/abs/1810.06394 (the
    parameter network x(s) shared by P-DQN, MP-DQN and TS-MP-DQN).

    :param observation_space: observation space
    :param action_space: the hybrid action space
    :param net_arch: hidden layer sizes
    :param features_extractor: network extracting features from observations
    :param features_dim: number of features
    :param layout: the validated hybrid action layout (the policy's, built once for the actor and the critic)
    :param activation_fn: activation function of the hidden layers
    :param normalize_images: whether to divide image observations by 255
    :param squash_output: ``True`` bounds the output with tanh; ``False`` gives a linear output, kept in
        bounds by inverting gradients during training and clipped when acting
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Tuple,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        layout: HybridActionLayout,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        squash_output: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
            squash_output=squash_output,
        )
        self.net_arch = net_arch
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self.layout = layout
        self.mu = nn.Sequential(
            *create_mlp(features_dim, layout.n_parameters, net_arch, activation_fn, squash_output=squash_output)
        )
        #: ``False`` makes the actor loss and the no-grad forward go through autograd and the modules always, as
        #: the fast path being off does (see :mod:`sb3_hybrid.common.fastpath`)
        self.allow_manual_gradients = True
        # Listed once: walking the modules for them costs more than the check they serve, made at every use.
        self._extractor_parameters = list(features_extractor.parameters())

    @property
    def manual_gradients(self) -> bool:
        """Whether the fast path's hand-written passes (:func:`~sb3_hybrid.common.fastpath.mlp_forward_saving`,
        :func:`~sb3_hybrid.common.fastpath.mlp_backward_saved`) stand for this actor's forward and backward now:
        ``mu`` is a plain MLP without hooks, ``forward`` is this class's, and the features extractor has no weights
        to train. Checked at each use, so a network changed after construction goes through autograd."""
        return (
            self.allow_manual_gradients
            and type(self).forward is ParameterActor.forward
            and fastpath.mlp_passes_apply(self, "mu", self._extractor_parameters)
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            features_dim=self.features_dim,
            activation_fn=self.activation_fn,
            features_extractor=self.features_extractor,
            layout=self.layout,
            squash_output=self.squash_output,
        )
        return data

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        features = self.extract_features(obs, self.features_extractor)
        if not th.is_grad_enabled() and self.manual_gradients:
            # Acting and the Q target: the same addmm calls as nn.Linear's, without a module call per layer.
            return fastpath.mlp_forward_saving(self.mu, features)[0]
        return self.mu(features)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation).clamp(-1.0, 1.0)


class MultiPassQEnsemble(nn.Module):
    """``n_networks`` Q-networks Q_i(s, k, x) for every discrete action k, held as one ensemble.

    Multi-pass (Bester et al., 2019): the input is repeated K times, copy k keeps only the parameters that
    action k owns (the others are zeroed), and output k is read from copy k, so Q_k depends on x_k alone.
    With ``multi_pass=False`` each network sees the whole joint vector once (P-DQN, Xiong et al., 2018), and
    every Q_k depends on every parameter.

    Each network is an MLP ``[features, parameters] -> net_arch -> K``. The networks' weights are stacked
    layer by layer (``(n, in, out)`` weights, ``(n, 1, out)`` biases), so that every layer of all networks and
    all K passes is ONE batched matmul, with no slicing, transposing or copying of weights on the way. At
    the paper's sizes a gradient step costs its number of tensor calls more than its arithmetic, which is
    why this makes twin critics nearly as cheap as one. The first layer is held as two weights, one for
    the state features and one for the parameters: the state part is the same in all K passes and is
    computed once. The networks stay independent (their own weights, gradients and gradient clipping), and
    each is initialised exactly as a :func:`~stable_baselines3.common.torch_layers.create_mlp` network.

    :param features_dim: number of state features
    :param layout: the hybrid action layout
    :param net_arch: hidden layer sizes of each network
    :param activation_fn: activation function of the hidden layers
    :param multi_pass: multi-pass (MP-DQN) or single pass over the joint parameters (P-DQN)
    :param n_networks: number of Q-networks
    """

    mask: th.Tensor

    def __init__(
        self,
        features_dim: int,
        layout: HybridActionLayout,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        multi_pass: bool = True,
        n_networks: int = 1,
    ):
        super().__init__()
        self.features_dim = features_dim
        self.n_discrete = layout.n_discrete
        self.multi_pass = multi_pass
        self.n_networks = n_networks
        # Built as create_mlp networks first, so that a seed gives the same initial weights as separate networks.
        n_inputs = features_dim + layout.n_parameters
        networks = [create_mlp(n_inputs, layout.n_discrete, net_arch, activation_fn) for _ in range(n_networks)]
        linears = [[m for m in net if isinstance(m, nn.Linear)] for net in networks]
        weights = [th.stack([layers[i].weight.detach().T for layers in linears]) for i in range(len(linears[0]))]
        biases = [th.stack([layers[i].bias.detach() for layers in linears]).unsqueeze(1) for i in range(len(linears[0]))]
        self.state_weight = nn.Parameter(weights[0][:, :features_dim].contiguous())
        self.parameter_weight = nn.Parameter(weights[0][:, features_dim:].contiguous())
        self.weights = nn.ParameterList([nn.Parameter(w.contiguous()) for w in weights[1:]])
        self.biases = nn.ParameterList([nn.Parameter(b) for b in biases])
        self.activation = activation_fn()
        # A buffer, not a parameter: it moves with .to(device) but is never trained nor soft-updated.
        self.register_buffer("mask", th.as_tensor(layout.parameter_mask()), persistent=False)

    @property
    def manual_gradients(self) -> bool:
        """Whether the fast path's hand-written passes can stand for this ensemble's backward passes (see
        :func:`~sb3_hybrid.common.fastpath.ensemble_passes_apply`); else :class:`HybridCritic` uses autograd."""
        return fastpath.ensemble_passes_apply(self)

    def network_parameters(self, index: int) -> list[th.Tensor]:
        """Network ``index``'s tensors, as views into the ensemble (writing into them writes into the network), in
        the order of :meth:`parameters` and in the ensemble's layout (weights ``(in, out)``, biases ``(1, out)``)."""
        return [p[index] for p in self.parameters()]

    def network_linear_layers(self, index: int) -> list[tuple[th.Tensor, th.Tensor]]:
        """Network ``index``'s layers as :class:`torch.nn.Linear` holds them, ``[(weight (out, in), bias (out,)), ...]``
        (copies; the first layer's weight spans ``[features, parameters]``)."""
        first = th.cat([self.state_weight[index], self.parameter_weight[index]]).T
        layers = [(first, self.biases[0][index, 0])]
        return layers + [(w[index].T, b[index, 0]) for w, b in zip(self.weights, self.biases[1:], strict=True)]

    def _hidden_weights(self) -> list[th.Tensor]:
        return fastpath.parameter_list(self.weights)

    def _biases(self) -> list[th.Tensor]:
        return fastpath.parameter_list(self.biases)

    def _layers(self, first: th.Tensor, networks: int | None) -> th.Tensor:
        """The output of the first layer ``first`` through the remaining layers."""
        # ``first`` is always a fresh tensor, which the fast path may activate in place.
        activate = fastpath.inplace_activation(self.activation)
        hidden = first
        for weight, bias in zip(self._hidden_weights(), self._biases()[1:], strict=True):
            if networks is not None:
                weight, bias = weight[:networks], bias[:networks]
            hidden = th.baddbmm(bias, activate(hidden), weight)
        return hidden

    def forward(self, features: th.Tensor, parameters: th.Tensor, networks: int | None = None) -> th.Tensor:
        """
        :param features: state features (B, F)
        :param parameters: joint scaled parameters (B, P)
        :param networks: evaluate only the first ``networks`` networks (``None``: all)
        :return: Q-values (n, B, K)
        """
        state_weight: th.Tensor = self.state_weight
        parameter_weight: th.Tensor = self.parameter_weight
        bias: th.Tensor = self._biases()[0]
        if networks is not None:
            state_weight, parameter_weight, bias = state_weight[:networks], parameter_weight[:networks], bias[:networks]
        n, k, b = state_weight.shape[0], self.n_discrete, features.shape[0]
        shared = th.baddbmm(bias, features.expand(n, *features.shape), state_weight)  # (n, B, H)
        if not self.multi_pass:
            return self._layers(shared + th.matmul(parameters, parameter_weight), networks)
        # The K passes, each with only its own action's parameters, stacked as K*B rows.
        own_parameters = (parameters.unsqueeze(0) * self.mask.unsqueeze(1)).view(1, k * b, -1)
        own = th.matmul(own_parameters, parameter_weight).view(n, k, b, -1)
        q_all = self._layers(own.add_(shared.unsqueeze(1)).view(n, k * b, -1), networks)  # (n, K*B, K)
        # Output k of pass k; the other K - 1 outputs of each pass are discarded (the last layer is tiny).
        return q_all.view(n, k, b, k).diagonal(dim1=1, dim2=3)

    def forward_taken(self, features: th.Tensor, parameters: th.Tensor, discrete: th.Tensor) -> th.Tensor:
        """Q-value of the taken discrete action only, (n, B, 1): one pass per sample instead of K.

        :param features: state features (B, F)
        :param parameters: joint scaled parameters (B, P)
        :param discrete: the discrete actions taken (B,), long
        """
        if self.multi_pass:
            parameters = parameters * self.mask[discrete]
        q = self.joint_pass(features, parameters)
        return q.gather(2, discrete.view(1, -1, 1).expand(self.n_networks, -1, 1))

    def joint_pass(self, features: th.Tensor, parameters: th.Tensor) -> th.Tensor:
        """Every network as a plain MLP on ``[features, parameters]`` with nothing masked, (n, B, K): P-DQN's
        forward, and the reference a multi-pass forward is checked against (pass k is this on ``x * mask[k]``).

        :param features: state features (B, F)
        :param parameters: joint scaled parameters (B, P)
        """
        first = th.baddbmm(self._biases()[0], features.expand(self.n_networks, *features.shape), self.state_weight)
        return self._layers(first + th.matmul(parameters, self.parameter_weight), None)

    def clip_grad_norm_(self, max_norm: float) -> None:
        """Clip the gradient norm of each network separately, as :func:`torch.nn.utils.clip_grad_norm_` would
        clip it on that network alone."""
        grads = [p.grad for p in self.parameters() if p.grad is not None]
        if not grads:
            return
        n = self.n_networks
        if n == 1:  # one network: the plain joint clip, in three tensor calls
            clip_grad_norm_(grads, max_norm)
            return
        norms = th.stack([th.linalg.vector_norm(g.reshape(n, -1), dim=1) for g in grads])  # (tensors, n)
        coefficients = (max_norm / (th.linalg.vector_norm(norms, dim=0) + 1e-6)).clamp(max=1.0)
        fastpath.mul_(grads, [coefficients.view(n, *([1] * (g.dim() - 1))) for g in grads])


class HybridCritic(BaseModel):
    """One or more multi-pass (or single-pass) Q-networks sharing a features extractor, as one ensemble.

    Paper: Bester, James and Konidaris, "Multi-Pass Q-Networks for Deep Reinforcement Learning with Parameterised
    Action Spaces" (2019), https://arxiv.org/abs/1905.04388; two of them are TS-MP-DQN's twin critics.

    :param observation_space: observation space
    :param action_space: the hybrid action space
    :param net_arch: hidden layer sizes of each Q-network
    :param features_extractor: network extracting features from observations
    :param features_dim: number of features
    :param layout: the validated hybrid action layout (the policy's, built once for the actor and the critic)
    :param activation_fn: activation function of the hidden layers
    :param normalize_images: whether to divide image observations by 255
    :param n_critics: number of Q-networks (2: twin Q-learning; 1: a single Q-network)
    :param share_features_extractor: whether the features extractor is the actor's (then only the actor
        loss trains it)
    :param multi_pass: multi-pass Q-networks (MP-DQN) or single pass over the joint parameters (P-DQN)
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Tuple,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        layout: HybridActionLayout,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        multi_pass: bool = True,
    ):
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        self.layout = layout
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.qf = MultiPassQEnsemble(features_dim, layout, net_arch, activation_fn, multi_pass, n_networks=n_critics)

    def _features(self, obs: PyTorchObs) -> th.Tensor:
        with th.set_grad_enabled(not self.share_features_extractor and th.is_grad_enabled()):
            return self.extract_features(obs, self.features_extractor)

    def forward(self, obs: PyTorchObs, parameters: th.Tensor) -> th.Tensor:
        """Q-values of every Q-network, stacked: (n_critics, B, K)."""
        return self.qf(self._features(obs), parameters)

    def q1_forward(self, obs: PyTorchObs, parameters: th.Tensor) -> th.Tensor:
        """Q-values (B, K) of the first Q-network only (acting, actor loss); no gradient to the features."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.qf(features, parameters, networks=1)[0]

    def regression_backward(
        self, obs: PyTorchObs, parameters: th.Tensor, discrete: th.Tensor, target: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """Compute the Q regression ``sum_i mean_b (Q_i(s, k, x) - y)^2`` at the taken actions and backpropagate it
        into the Q-networks (and the critic's own features extractor, if it has weights).

        :param obs: observations
        :param parameters: joint scaled parameters of the taken actions (B, P)
        :param discrete: the discrete actions taken (B,), long
        :param target: the target y (B, 1), without gradient
        :return: the loss and the batch mean of Q_1, both detached
        """
        features = self._features(obs)
        if self.qf.manual_gradients:
            loss, mean_q, feature_grad = fastpath.ensemble_regression_backward(self.qf, features, parameters, discrete, target)
            if feature_grad is not None:
                features.backward(feature_grad)
            return loss, mean_q
        current_q = self.qf.forward_taken(features, parameters, discrete)
        loss = (current_q - target).square().mean(dim=(1, 2)).sum()
        loss.backward()
        return loss.detach(), current_q[0].detach().mean()

    def q1_parameter_gradient(self, obs: PyTorchObs, parameters: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``mean_b sum_k Q_1(s_b, k, x_k,b)`` and its gradient w.r.t. ``parameters`` (B, P), both detached: what the
        actor loss needs, without the Q-networks' own weight gradients."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        if self.qf.manual_gradients:
            return fastpath.ensemble_q1_parameter_gradient(self.qf, features, parameters.detach())
        inputs = parameters.detach().requires_grad_(True)
        value = self.qf(features, inputs, networks=1)[0].sum(dim=1).mean()
        (grad,) = th.autograd.grad(value, inputs)
        return value.detach(), grad

    def clip_grad_norm_(self, max_norm: float) -> None:
        """Clip the gradients of each Q-network to ``max_norm``, and those of the critic's own features extractor
        (when it has trainable weights and is not the actor's) as a network of its own."""
        self.qf.clip_grad_norm_(max_norm)
        if not self.share_features_extractor:
            extractor = [p for p in self.features_extractor.parameters() if p.grad is not None]
            if extractor:
                th.nn.utils.clip_grad_norm_(extractor, max_norm)


class HybridPolicy(HybridBasePolicy):
    """Policy for hybrid actions: a parameter actor, Q-network(s), and target copies of both.

    Paper: Zhang, Jin, Wang, Zhu and Tomizuka, "Learning Insertion Primitives with Discrete-Continuous Hybrid
    Action Space for Robotic Assembly Tasks" (ICRA 2022), https://arxiv.org/abs/2110.12618 (TS-MP-DQN).

    Acting: the actor gives the parameters of every discrete action, smoothed with the clipped Gaussian noise
    that :meth:`predict_flat` is given; the discrete action is the argmax of the first Q-network at those
    parameters. The policy holds no noise of its own: the smoothing sigma (a schedule), its clip and the
    epsilon-greedy choice of k are the algorithm's, which passes sigma and clip with every call, when acting
    and in training alike (see TS-MP-DQN), as SB3's DQN keeps epsilon. So the policy alone (``predict``) acts
    greedily at the actor's parameters.

    :param observation_space: observation space
    :param action_space: the hybrid action space, in any of the forms of :mod:`sb3_hybrid.common.spaces`
    :param lr_schedule: learning rate schedule (the algorithm sets the actor's rate separately)
    :param net_arch: hidden layers, a list for both networks or ``dict(pi=[...], qf=[...])``
        (default: two layers of 128, as in the TS-MP-DQN paper)
    :param activation_fn: activation function (default ReLU, as in the paper)
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments for the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer class (Adam by default)
    :param optimizer_kwargs: keyword arguments for the optimizer, excluding the learning rate; Adam and AdamW run
        PyTorch's fused implementation (on CPU from torch 2.4 on) unless ``fused`` or ``foreach`` is given here
    :param n_critics: number of Q-networks
    :param share_features_extractor: whether actor and Q-networks share the features extractor
    :param action_parameter_sizes: parameter layout (one size per discrete action); ``None`` infers an
        equal split (or takes ``action_form``'s)
    :param multi_pass: multi-pass Q-networks (MP-DQN) or a single pass over the joint parameters (P-DQN)
    :param parameter_bounding: ``"tanh"`` squashes the actor output; ``"inverting_gradients"`` keeps it
        linear and bounds it by inverting gradients in training (as the reference MP-DQN code does)
    :param action_form: the action space's form as the algorithm validated it (its layout then goes to the
        actor and the critic as it is); ``None`` builds it from ``action_space`` and ``action_parameter_sizes``
    """

    actor: ParameterActor
    actor_target: ParameterActor
    critic: HybridCritic
    critic_target: HybridCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Tuple,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        action_parameter_sizes: Sequence[int] | None = None,
        multi_pass: bool = True,
        parameter_bounding: str = "tanh",
        action_form: HybridActionForm | None = None,
    ):
        if parameter_bounding not in PARAMETER_BOUNDINGS:
            raise ValueError(f"parameter_bounding must be one of {PARAMETER_BOUNDINGS}, got {parameter_bounding!r}")
        if action_form is None:
            action_form = hybrid_action_form(action_space, action_parameter_sizes)
        elif action_parameter_sizes is not None and tuple(action_parameter_sizes) != action_form.layout.parameter_sizes:
            raise HybridActionSpaceError(
                f"`{LAYOUT_ATTRIBUTE}`={tuple(action_parameter_sizes)} disagrees with the action form's "
                f"{action_form.layout.parameter_sizes}"
            )
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=parameter_bounding == "tanh",
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [128, 128]
        actor_arch, critic_arch = get_actor_critic_arch(net_arch)
        #: how the env writes its actions; predict converts the flat actions into it
        self.action_form = action_form
        self.layout = action_form.layout
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.n_critics = n_critics
        self.share_features_extractor = share_features_extractor
        self.action_parameter_sizes = self.layout.parameter_sizes
        self.multi_pass = multi_pass
        self.parameter_bounding = parameter_bounding
        common = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "layout": self.layout,
            "activation_fn": activation_fn,
            "normalize_images": normalize_images,
        }
        self.actor_kwargs = {**common, "net_arch": actor_arch, "squash_output": parameter_bounding == "tanh"}
        self.critic_kwargs = {
            **common,
            "net_arch": critic_arch,
            "n_critics": n_critics,
            "share_features_extractor": share_features_extractor,
            "multi_pass": multi_pass,
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.make_actor()
        self.actor_target = self.make_actor()
        self.actor_target.load_state_dict(self.actor.state_dict())
        optimizer_kwargs = self._build_optimizer_kwargs()
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **optimizer_kwargs)  # type: ignore[call-arg]
        if self.share_features_extractor:
            self.critic = self.make_critic(features_extractor=self.actor.features_extractor)
            self.critic_target = self.make_critic(features_extractor=self.actor_target.features_extractor)
            critic_parameters = [p for name, p in self.critic.named_parameters() if "features_extractor" not in name]
        else:
            self.critic = self.make_critic()
            self.critic_target = self.make_critic()
            critic_parameters = list(self.critic.parameters())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic.optimizer = self.optimizer_class(critic_parameters, lr=lr_schedule(1), **optimizer_kwargs)  # type: ignore[call-arg]
        self.actor_target.set_training_mode(False)
        self.critic_target.set_training_mode(False)

    def _build_optimizer_kwargs(self) -> dict[str, Any]:
        # Not stored back into optimizer_kwargs: a saved model records only what the user asked for.
        kwargs = dict(self.optimizer_kwargs)
        # torch runs fused Adam on CPU from 2.4 on, on CUDA from 2.0 on.
        devices = ("cpu", "cuda") if torch_version >= "2.4" else ("cuda",)
        fusable = self.optimizer_class in (th.optim.Adam, th.optim.AdamW) and self.device.type in devices
        if fusable and "fused" not in kwargs and "foreach" not in kwargs:
            kwargs["fused"] = True
        return kwargs

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_critics=self.n_critics, multi_pass=self.multi_pass, parameter_bounding=self.parameter_bounding)
        return data

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> ParameterActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return ParameterActor(**actor_kwargs).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> HybridCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return HybridCritic(**critic_kwargs).to(self.device)

    @staticmethod
    def smooth(parameters: th.Tensor, noise_std: float, noise_clip: float, clip: bool = True) -> th.Tensor:
        """Policy smoothing: ``clip(x + clip(N(0, noise_std), -noise_clip, noise_clip), -1, 1)`` in scaled units.

        :param parameters: scaled parameters (B, P)
        :param noise_std: standard deviation sigma of the noise; 0 adds none
        :param noise_clip: clip c of the noise
        :param clip: whether to clip the result to [-1, 1] (inverting gradients needs the unclipped value)
        """
        if noise_std > 0:
            noise = th.randn_like(parameters).mul_(noise_std).clamp_(-noise_clip, noise_clip)
            parameters = parameters + noise
        return parameters.clamp(-1.0, 1.0) if clip else parameters

    def forward(
        self,
        obs: PyTorchObs,
        noise_std: float = 0.0,
        noise_clip: float = float("inf"),
        action_masks: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor]:
        """Greedy discrete actions (B,) and scaled parameters (B, P), smoothed as :meth:`smooth` with ``noise_std``
        and ``noise_clip`` (the default adds no noise); with ``action_masks`` (B, K) the argmax runs over the valid
        actions only."""
        parameters = self.smooth(self.actor(obs), noise_std, noise_clip)
        q_values = self.critic.q1_forward(obs, parameters)
        if action_masks is not None:
            q_values = q_values.masked_fill(~action_masks.to(th.bool), -th.inf)
        discrete = q_values.argmax(dim=1)
        return discrete, parameters

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        discrete, parameters = self(observation)
        return th.cat([discrete.unsqueeze(1).to(parameters.dtype), parameters], dim=1)

    def _predict_env_actions(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None
    ) -> tuple[list[Any], bool]:
        # Greedy whatever ``deterministic`` says: the smoothing noise and epsilon are the algorithm's.
        actions, vectorized_env = self.predict_flat(observation, action_masks=action_masks)
        return [self.action_form.to_env(k, x) for k, x in actions], vectorized_env

    def predict_flat(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        noise_std: float = 0.0,
        noise_clip: float = float("inf"),
        action_masks: np.ndarray | None = None,
    ) -> tuple[list[FlatHybridAction], bool]:
        """The flat actions ``(k, x)`` for one observation or a batch, ``x`` the parameters of all discrete actions
        in ``[low, high]`` (float32), and whether the observation was a batch.

        :param observation: the input observation (one, or a batch as a VecEnv gives it)
        :param noise_std: sigma of the smoothing noise on the scaled parameters (the default adds none)
        :param noise_clip: clip c of that noise (the default leaves it unclipped)
        :param action_masks: one mask or a batch of masks (B, K), ``True`` where a discrete action is valid; ``None``
            takes the argmax over all K
        """
        obs_tensor, vectorized_env, masks = self._predict_inputs(observation, action_masks, (self.layout.n_discrete,))
        with th.no_grad():
            discrete, parameters = self(obs_tensor, noise_std, noise_clip, masks)
        ks = discrete.cpu().numpy()
        xs = np.clip(self.layout.unscale(parameters.cpu().numpy()), self.layout.low, self.layout.high).astype(np.float32)
        return [(int(k), x) for k, x in zip(ks, xs, strict=True)], vectorized_env

    def set_training_mode(self, mode: bool) -> None:
        # Called before every env step and every train call, alternating: Module.train's recursive walk costs more
        # than these small networks' forward, so the flag is set on a list of the modules made at the first call
        # (the actor and the critic keep their modules for the policy's life).
        modules = self.__dict__.get("_mode_modules")
        if modules is None:
            modules = [*self.actor.modules(), *self.critic.modules()]
            self.__dict__["_mode_modules"] = modules
        for module in modules:
            object.__setattr__(module, "training", mode)
        self.training = mode


MlpPolicy = HybridPolicy


class MultiInputPolicy(HybridPolicy):
    """:class:`HybridPolicy` for Dict observation spaces (features from SB3's ``CombinedExtractor``).

    :param observation_space: observation space (a Dict)
    :param action_space: the hybrid action space
    :param lr_schedule: learning rate schedule
    :param net_arch: hidden layers, a list or ``dict(pi=[...], qf=[...])``
    :param activation_fn: activation function
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments for the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer class
    :param optimizer_kwargs: keyword arguments for the optimizer
    :param n_critics: number of Q-networks
    :param share_features_extractor: whether actor and Q-networks share the features extractor
    :param action_parameter_sizes: parameter layout
    :param multi_pass: multi-pass Q-networks or a single pass
    :param parameter_bounding: ``"tanh"`` or ``"inverting_gradients"``
    :param action_form: the action space's form as the algorithm validated it; ``None`` builds it
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Tuple,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        action_parameter_sizes: Sequence[int] | None = None,
        multi_pass: bool = True,
        parameter_bounding: str = "tanh",
        action_form: HybridActionForm | None = None,
    ):
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            n_critics,
            share_features_extractor,
            action_parameter_sizes,
            multi_pass,
            parameter_bounding,
            action_form,
        )
