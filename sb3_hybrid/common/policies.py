"""Networks and the policy shared by the hybrid-action algorithms (TS-MP-DQN, MP-DQN, P-DQN).

All parameters are handled in the scaled space ``[-1, 1]`` inside the networks; :meth:`HybridPolicy.predict`
unscales them to the env's ``[low, high]``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any, cast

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
from torch import nn
from torch.nn import functional as F

from sb3_hybrid.common.spaces import HybridActionLayout, hybrid_action_layout

#: how the actor keeps parameters inside their bounds
PARAMETER_BOUNDINGS = ("tanh", "inverting_gradients")


class ParameterActor(BasePolicy):
    """The actor mu(s): the parameters of ALL K discrete actions at once, scaled to [-1, 1].

    :param observation_space: observation space
    :param action_space: the hybrid action space
    :param net_arch: hidden layer sizes
    :param features_extractor: network extracting features from observations
    :param features_dim: number of features
    :param activation_fn: activation function of the hidden layers
    :param normalize_images: whether to divide image observations by 255
    :param action_parameter_sizes: parameter layout (one size per discrete action)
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
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        action_parameter_sizes: Sequence[int] | None = None,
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
        self.action_parameter_sizes = action_parameter_sizes
        layout = hybrid_action_layout(action_space, action_parameter_sizes)
        self.mu = nn.Sequential(
            *create_mlp(features_dim, layout.n_parameters, net_arch, activation_fn, squash_output=squash_output)
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            features_dim=self.features_dim,
            activation_fn=self.activation_fn,
            features_extractor=self.features_extractor,
            action_parameter_sizes=self.action_parameter_sizes,
            squash_output=self.squash_output,
        )
        return data

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        return self.mu(self.extract_features(obs, self.features_extractor))

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation).clamp(-1.0, 1.0)


class MultiPassQNetwork(nn.Module):
    """Q(s, k, x) for every discrete action k, from state features and the joint parameter vector.

    Multi-pass (Bester et al., 2019): the input is repeated K times, copy k keeps only the parameters that
    action k owns (the others are zeroed), all K copies go through the network in ONE batched call, and
    output k is read from copy k. So Q_k depends on x_k alone. With ``multi_pass=False`` the network sees
    the whole joint vector once (P-DQN, Xiong et al., 2018), and every Q_k depends on every parameter.

    :param features_dim: number of state features
    :param layout: the hybrid action layout
    :param net_arch: hidden layer sizes
    :param activation_fn: activation function of the hidden layers
    :param multi_pass: multi-pass (MP-DQN) or single pass over the joint parameters (P-DQN)
    """

    mask: th.Tensor

    def __init__(
        self,
        features_dim: int,
        layout: HybridActionLayout,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        multi_pass: bool = True,
    ):
        super().__init__()
        self.n_discrete = layout.n_discrete
        self.multi_pass = multi_pass
        self.q_net = nn.Sequential(*create_mlp(features_dim + layout.n_parameters, layout.n_discrete, net_arch, activation_fn))
        # A buffer, not a parameter: it moves with .to(device) but is never trained nor soft-updated.
        self.register_buffer("mask", th.as_tensor(layout.parameter_mask()), persistent=False)

    def forward(self, features: th.Tensor, parameters: th.Tensor) -> th.Tensor:
        """
        :param features: state features (B, F)
        :param parameters: joint scaled parameters (B, P)
        :return: Q-values (B, K)
        """
        if not self.multi_pass:
            return self.q_net(th.cat([features, parameters], dim=1))
        own_parameters = parameters.unsqueeze(0) * self.mask.unsqueeze(1)  # (K passes, B, P)
        if len(self.q_net) == 1:  # no hidden layer: the first layer is the output layer
            passes = th.cat([features.unsqueeze(0).expand(self.n_discrete, *features.shape), own_parameters], dim=2)
            return self.q_net(passes).diagonal(dim1=0, dim2=2)
        # The state part of the first layer is the same in every pass: compute it once, not K times.
        first, last = cast(nn.Linear, self.q_net[0]), cast(nn.Linear, self.q_net[-1])
        n_features = features.shape[1]
        shared = F.linear(features, first.weight[:, :n_features], first.bias)
        hidden = shared.unsqueeze(0) + th.matmul(own_parameters, first.weight[:, n_features:].T)
        # Iterating, not slicing: slicing a Sequential builds a new module on every call.
        for layer in itertools.islice(self.q_net, 1, len(self.q_net) - 1):
            hidden = layer(hidden)
        # Pass k only needs output k: one row of the last layer per pass instead of the whole matrix.
        q_values = th.bmm(hidden, last.weight.unsqueeze(2)).squeeze(2) + last.bias.unsqueeze(1)
        return q_values.T

    def forward_taken(self, features: th.Tensor, parameters: th.Tensor, discrete: th.Tensor) -> th.Tensor:
        """Q-value of the taken discrete action only, (B, 1): one pass per sample instead of K.

        :param features: state features (B, F)
        :param parameters: joint scaled parameters (B, P)
        :param discrete: the discrete actions taken (B,), long
        """
        if self.multi_pass:
            parameters = parameters * self.mask[discrete]
        return self.q_net(th.cat([features, parameters], dim=1)).gather(1, discrete.unsqueeze(1))


class HybridCritic(BaseModel):
    """One or more multi-pass (or single-pass) Q-networks sharing a features extractor.

    :param observation_space: observation space
    :param action_space: the hybrid action space
    :param net_arch: hidden layer sizes of each Q-network
    :param features_extractor: network extracting features from observations
    :param features_dim: number of features
    :param activation_fn: activation function of the hidden layers
    :param normalize_images: whether to divide image observations by 255
    :param n_critics: number of Q-networks (2: twin Q-learning; 1: a single Q-network)
    :param share_features_extractor: whether the features extractor is the actor's (then only the actor
        loss trains it)
    :param action_parameter_sizes: parameter layout (one size per discrete action)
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
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        action_parameter_sizes: Sequence[int] | None = None,
        multi_pass: bool = True,
    ):
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        layout = hybrid_action_layout(action_space, action_parameter_sizes)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_networks: list[MultiPassQNetwork] = []
        for idx in range(n_critics):
            q_net = MultiPassQNetwork(features_dim, layout, net_arch, activation_fn, multi_pass=multi_pass)
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def forward(self, obs: PyTorchObs, parameters: th.Tensor) -> tuple[th.Tensor, ...]:
        """Q-values (B, K) of every Q-network."""
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net(features, parameters) for q_net in self.q_networks)

    def forward_taken(self, obs: PyTorchObs, parameters: th.Tensor, discrete: th.Tensor) -> tuple[th.Tensor, ...]:
        """Q-values (B, 1) of the taken discrete actions, from every Q-network (what the Q regression needs)."""
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net.forward_taken(features, parameters, discrete) for q_net in self.q_networks)

    def q1_forward(self, obs: PyTorchObs, parameters: th.Tensor) -> th.Tensor:
        """Q-values (B, K) of the first Q-network only (acting, actor loss); no gradient to the features."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, parameters)


class HybridPolicy(BasePolicy):
    """Policy for hybrid actions: a parameter actor, Q-network(s), and target copies of both.

    Acting: the actor gives the parameters of every discrete action; when not deterministic they are
    smoothed with clipped Gaussian noise of standard deviation ``parameter_noise_std`` (the algorithm
    updates it, see TS-MP-DQN); the discrete action is the argmax of the first Q-network at those
    parameters. Epsilon-greedy exploration over k is the algorithm's job, as in SB3's DQN.

    :param observation_space: observation space
    :param action_space: the hybrid action space ``Tuple((Discrete(K), Box(low, high, (P,))))``
    :param lr_schedule: learning rate schedule (the algorithm sets the actor's rate separately)
    :param net_arch: hidden layers, a list for both networks or ``dict(pi=[...], qf=[...])``
        (default: two layers of 128, as in the TS-MP-DQN paper)
    :param activation_fn: activation function (default ReLU, as in the paper)
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments for the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer class (Adam by default)
    :param optimizer_kwargs: keyword arguments for the optimizer, excluding the learning rate
    :param n_critics: number of Q-networks
    :param share_features_extractor: whether actor and Q-networks share the features extractor
    :param action_parameter_sizes: parameter layout (one size per discrete action); ``None`` infers an
        equal split
    :param multi_pass: multi-pass Q-networks (MP-DQN) or a single pass over the joint parameters (P-DQN)
    :param parameter_bounding: ``"tanh"`` squashes the actor output; ``"inverting_gradients"`` keeps it
        linear and bounds it by inverting gradients in training (as the reference MP-DQN code does)
    :param noise_clip: clip c of the smoothing noise, in scaled units (paper: e^-2)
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
        noise_clip: float = float(np.exp(-2.0)),
    ):
        if parameter_bounding not in PARAMETER_BOUNDINGS:
            raise ValueError(f"parameter_bounding must be one of {PARAMETER_BOUNDINGS}, got {parameter_bounding!r}")
        layout = hybrid_action_layout(action_space, action_parameter_sizes)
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
        self.layout = layout
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.n_critics = n_critics
        self.share_features_extractor = share_features_extractor
        self.action_parameter_sizes = self.layout.parameter_sizes
        self.multi_pass = multi_pass
        self.parameter_bounding = parameter_bounding
        self.noise_clip = noise_clip
        #: standard deviation of the smoothing noise used when acting non-deterministically (scaled units)
        self.parameter_noise_std = 0.0
        common = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "activation_fn": activation_fn,
            "normalize_images": normalize_images,
            "action_parameter_sizes": self.action_parameter_sizes,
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
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        if self.share_features_extractor:
            self.critic = self.make_critic(features_extractor=self.actor.features_extractor)
            self.critic_target = self.make_critic(features_extractor=self.actor_target.features_extractor)
            critic_parameters = [p for name, p in self.critic.named_parameters() if "features_extractor" not in name]
        else:
            self.critic = self.make_critic()
            self.critic_target = self.make_critic()
            critic_parameters = list(self.critic.parameters())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic.optimizer = self.optimizer_class(critic_parameters, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.actor_target.set_training_mode(False)
        self.critic_target.set_training_mode(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            lr_schedule=self._dummy_schedule,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            share_features_extractor=self.share_features_extractor,
            action_parameter_sizes=self.action_parameter_sizes,
            multi_pass=self.multi_pass,
            parameter_bounding=self.parameter_bounding,
            noise_clip=self.noise_clip,
        )
        return data

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> ParameterActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return ParameterActor(**actor_kwargs).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> HybridCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return HybridCritic(**critic_kwargs).to(self.device)

    def smooth(self, parameters: th.Tensor, std: float, clip: bool = True) -> th.Tensor:
        """Policy smoothing: ``clip(x + clip(N(0, std), -c, c), -1, 1)`` in scaled units.

        :param parameters: scaled parameters (B, P)
        :param std: standard deviation of the noise; 0 adds none
        :param clip: whether to clip the result to [-1, 1] (inverting gradients needs the unclipped value)
        """
        if std > 0:
            noise = (th.randn_like(parameters) * std).clamp(-self.noise_clip, self.noise_clip)
            parameters = parameters + noise
        return parameters.clamp(-1.0, 1.0) if clip else parameters

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """Greedy discrete actions (B,) and scaled parameters (B, P), smoothed unless ``deterministic``."""
        parameters = self.actor(obs)
        parameters = self.smooth(parameters, 0.0 if deterministic else self.parameter_noise_std)
        discrete = self.critic.q1_forward(obs, parameters).argmax(dim=1)
        return discrete, parameters

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        discrete, parameters = self(observation, deterministic)
        return th.cat([discrete.unsqueeze(1).to(parameters.dtype), parameters], dim=1)

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[tuple[int, np.ndarray] | list[tuple[int, np.ndarray]], tuple[np.ndarray, ...] | None]:
        """Return ``(k, x)`` for one observation, or a list of per-env ``(k, x)`` for a batch (what a VecEnv steps).

        ``x`` holds the parameters of all discrete actions in the env's units ``[low, high]``.
        """
        self.set_training_mode(False)
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "predict() got a tuple (obs, info): pass the observation only; `obs, info = env.reset()` is the "
                "Gymnasium API, `obs = vec_env.reset()` the VecEnv API"
            )
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        with th.no_grad():
            discrete, parameters = self(obs_tensor, deterministic)
        ks = discrete.cpu().numpy()
        xs = np.clip(self.layout.unscale(parameters.cpu().numpy()), self.layout.low, self.layout.high).astype(np.float32)
        actions = [(int(k), x) for k, x in zip(ks, xs, strict=True)]
        if not vectorized_env:
            return actions[0], state
        return actions, state

    def set_training_mode(self, mode: bool) -> None:
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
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
    :param noise_clip: clip of the smoothing noise, scaled units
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
        noise_clip: float = float(np.exp(-2.0)),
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
            noise_clip,
        )
