"""The actor-critic policy of HPPO: categorical head(s) over k, a Gaussian head over the parameters, one value function.

The parameters are handled in the scaled space ``[-1, 1]`` (the Gaussian's mean is unbounded, as SB3's PPO's is);
:meth:`HybridActorCriticPolicy.predict_heads` clips them to ``[-1, 1]`` and unscales them to the env's ``[low, high]``,
and ``predict`` writes each action in the env's own form (see :mod:`sb3_hybrid.common.spaces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_hybrid.common.distributions import HybridDistribution
from sb3_hybrid.common.prediction import HybridBasePolicy
from sb3_hybrid.common.spaces import HybridActionHeads, hybrid_action_heads


def _mlp(input_dim: int, net_arch: list[int], activation_fn: type[nn.Module]) -> nn.Sequential:
    return nn.Sequential(*create_mlp(input_dim, -1, net_arch, activation_fn)) if net_arch else nn.Sequential()


class HybridActorCriticPolicy(HybridBasePolicy):
    """Actor-critic policy for hybrid actions (H-PPO).

    Paper: Fan, Su, Zhang, Zhang and Zhou, "Hybrid Actor-Critic Reinforcement Learning in Parameterized Action Space"
    (IJCAI 2019), https://arxiv.org/abs/1903.01344.

    Two actors and one critic. The discrete actor gives the logits of every categorical head, the continuous actor the
    mean of a Gaussian over all P scaled parameters (its log standard deviation is a state-independent parameter, as
    in SB3's PPO); the critic gives V(s). With ``share_encoder=True`` (the default, as in the paper) the two actors
    share their hidden layers (the ``pi`` part of ``net_arch``) and differ only in their output layers; with ``False``
    each actor has hidden layers of its own, both of the ``pi`` sizes. The critic always has its own (``vf``).
    ``share_features_extractor`` is SB3's option for the features extractor before those layers.

    :param observation_space: observation space
    :param action_space: a hybrid action space in any of the forms of :mod:`sb3_hybrid.common.spaces`, or
        ``Tuple((MultiDiscrete(nvec), Box(P)))``
    :param lr_schedule: learning rate schedule
    :param net_arch: hidden layers: a list for both the actors and the critic, or ``dict(pi=[...], vf=[...])``
        (default: ``dict(pi=[64, 64], vf=[64, 64])``, SB3's PPO default)
    :param activation_fn: activation function of the hidden layers (default Tanh, as SB3's PPO)
    :param ortho_init: orthogonal initialisation, with SB3's PPO gains (0.01 for the action outputs, 1 for the value)
    :param log_std_init: initial log standard deviation of the Gaussian, in scaled units
    :param share_encoder: whether the discrete and the continuous actor share their hidden layers
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments for the features extractor
    :param share_features_extractor: whether the actors and the critic share the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer class (Adam by default)
    :param optimizer_kwargs: keyword arguments for the optimizer (default ``eps=1e-5``, as SB3's PPO)
    :param action_parameter_sizes: the parameter layout (one size per discrete action); ``None`` reads it from the
        action space or infers the equal split (see :func:`~sb3_hybrid.common.spaces.hybrid_action_form`)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Tuple,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        log_std_init: float = 0.0,
        share_encoder: bool = True,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = True,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        action_parameter_sizes: Sequence[int] | None = None,
    ):
        if optimizer_kwargs is None:
            optimizer_kwargs = {}
            if optimizer_class == th.optim.Adam:
                optimizer_kwargs["eps"] = 1e-5
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = {"pi": [64, 64], "vf": [64, 64]}
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.ortho_init = ortho_init
        self.log_std_init = log_std_init
        self.share_encoder = share_encoder
        self.share_features_extractor = share_features_extractor
        self.action_parameter_sizes = None if action_parameter_sizes is None else tuple(action_parameter_sizes)
        #: the heads and the conversion to the env's form
        self.heads: HybridActionHeads = hybrid_action_heads(action_space, self.action_parameter_sizes)
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        pi_arch, vf_arch = (
            (self.net_arch["pi"], self.net_arch["vf"]) if isinstance(self.net_arch, dict) else (self.net_arch,) * 2
        )
        self.features_extractor = self.make_features_extractor()
        self.features_dim = self.features_extractor.features_dim
        if self.share_features_extractor:
            self.pi_features_extractor = self.features_extractor
            self.vf_features_extractor = self.features_extractor
        else:
            self.pi_features_extractor = self.features_extractor
            self.vf_features_extractor = self.make_features_extractor()
        last_pi = pi_arch[-1] if pi_arch else self.features_dim
        last_vf = vf_arch[-1] if vf_arch else self.features_dim
        self.discrete_net = _mlp(self.features_dim, list(pi_arch), self.activation_fn)
        self.parameter_net = (
            self.discrete_net if self.share_encoder else _mlp(self.features_dim, list(pi_arch), self.activation_fn)
        )
        self.value_encoder = _mlp(self.features_dim, list(vf_arch), self.activation_fn)
        self.logits_net = nn.Linear(last_pi, self.heads.mask_size)
        self.mean_net = nn.Linear(last_pi, self.heads.n_parameters)
        self.value_net = nn.Linear(last_vf, 1)
        self.log_std = nn.Parameter(th.ones(self.heads.n_parameters) * self.log_std_init, requires_grad=True)
        owners = self.heads.parameter_owners()
        self.register_buffer(
            "parameter_owners", th.as_tensor(owners if owners is not None else np.zeros((0, 0))), persistent=False
        )
        if self.ortho_init:
            gains: dict[nn.Module, float] = {
                self.discrete_net: np.sqrt(2),
                self.parameter_net: np.sqrt(2),
                self.value_encoder: np.sqrt(2),
                self.logits_net: 0.01,
                self.mean_net: 0.01,
                self.value_net: 1.0,
            }
            if not self.share_features_extractor:
                gains[self.pi_features_extractor] = np.sqrt(2)
                gains[self.vf_features_extractor] = np.sqrt(2)
            else:
                gains[self.features_extractor] = np.sqrt(2)
            for module, gain in gains.items():
                module.apply(partial(self.init_weights, gain=gain))
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(ortho_init=self.ortho_init, log_std_init=self.log_std_init, share_encoder=self.share_encoder)
        return data

    def _distribution(self, obs: PyTorchObs, action_masks: th.Tensor | None) -> tuple[HybridDistribution, th.Tensor]:
        """The action distribution at ``obs`` and the features the critic reads."""
        pi_features = self.extract_features(obs, self.pi_features_extractor)
        vf_features = pi_features if self.share_features_extractor else self.extract_features(obs, self.vf_features_extractor)
        discrete_latent = self.discrete_net(pi_features)
        parameter_latent = discrete_latent if self.share_encoder else self.parameter_net(pi_features)
        owners: th.Tensor | None = self.parameter_owners if self.parameter_owners.numel() else None  # type: ignore[assignment, operator]
        distribution = HybridDistribution(self.heads.discrete_sizes, owners).proba_distribution(
            self.logits_net(discrete_latent), self.mean_net(parameter_latent), self.log_std, action_masks
        )
        return distribution, vf_features

    def get_distribution(self, obs: PyTorchObs, action_masks: th.Tensor | None = None) -> HybridDistribution:
        """The action distribution at ``obs``.

        :param obs: observations
        :param action_masks: (B, mask size) booleans, or ``None``
        """
        return self._distribution(obs, action_masks)[0]

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        """The value estimates (B, 1).

        :param obs: observations
        """
        features = self.extract_features(obs, self.vf_features_extractor)
        return self.value_net(self.value_encoder(features))

    def forward(  # type: ignore[override]
        self, obs: PyTorchObs, deterministic: bool = False, action_masks: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """Sample actions and evaluate them.

        :param obs: observations
        :param deterministic: take the most likely actions
        :param action_masks: (B, mask size) booleans, or ``None``
        :return: the choices (B, n_heads), the scaled parameters (B, P), the values (B, 1), the discrete and the
            parameter log-probabilities (B,)
        """
        distribution, vf_features = self._distribution(obs, action_masks)
        discrete, parameters = distribution.get_actions(deterministic)
        log_d, log_c = distribution.log_prob(discrete, parameters)
        values = self.value_net(self.value_encoder(vf_features))
        return discrete, parameters, values, log_d, log_c

    def evaluate_actions(
        self, obs: PyTorchObs, discrete: th.Tensor, parameters: th.Tensor, action_masks: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """Evaluate stored actions under the current policy.

        :param obs: observations
        :param discrete: the choices (B, n_heads)
        :param parameters: the scaled parameters (B, P), as sampled
        :param action_masks: the masks they were sampled under, or ``None``
        :return: the values (B, 1), the discrete and the parameter log-probabilities (B,), and the two entropies (B,)
        """
        distribution, vf_features = self._distribution(obs, action_masks)
        log_d, log_c = distribution.log_prob(discrete, parameters)
        entropy_d, entropy_c = distribution.entropy(discrete)
        return self.value_net(self.value_encoder(vf_features)), log_d, log_c, entropy_d, entropy_c

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        discrete, parameters, *_ = self(observation, deterministic)
        return th.cat([discrete.to(parameters.dtype), parameters], dim=1)

    def predict_heads(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """The choices (n, n_heads) and the parameters (n, P) in the env's units (clipped to the bounds) for one
        observation or a batch, and whether it was a batch.

        :param observation: one observation, or a batch as a VecEnv gives it
        :param deterministic: take the most likely actions
        :param action_masks: one mask or a batch of masks (one per observation), or ``None``
        """
        obs_tensor, vectorized_env, masks = self._predict_inputs(observation, action_masks, self.heads.discrete_sizes)
        with th.no_grad():
            discrete, parameters, *_ = self(obs_tensor, deterministic, masks)
        xs = self.heads.unscale(np.clip(parameters.cpu().numpy(), -1.0, 1.0))
        xs = np.clip(xs, self.heads.low, self.heads.high).astype(np.float32)
        return discrete.cpu().numpy(), xs, vectorized_env

    def _predict_env_actions(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None
    ) -> tuple[list[Any], bool]:
        discrete, xs, vectorized_env = self.predict_heads(observation, deterministic, action_masks)
        return [self.heads.to_env(k, x) for k, x in zip(discrete, xs, strict=True)], vectorized_env


MlpPolicy = HybridActorCriticPolicy


class MultiInputPolicy(HybridActorCriticPolicy):
    """:class:`HybridActorCriticPolicy` for Dict observation spaces (features from SB3's ``CombinedExtractor``).

    :param observation_space: observation space (a Dict)
    :param action_space: the hybrid action space
    :param lr_schedule: learning rate schedule
    :param net_arch: hidden layers, a list or ``dict(pi=[...], vf=[...])``
    :param activation_fn: activation function
    :param ortho_init: orthogonal initialisation
    :param log_std_init: initial log standard deviation
    :param share_encoder: whether the two actors share their hidden layers
    :param features_extractor_class: features extractor to use
    :param features_extractor_kwargs: keyword arguments for the features extractor
    :param share_features_extractor: whether the actors and the critic share the features extractor
    :param normalize_images: whether to divide image observations by 255
    :param optimizer_class: optimizer class
    :param optimizer_kwargs: keyword arguments for the optimizer
    :param action_parameter_sizes: the parameter layout
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Tuple,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        log_std_init: float = 0.0,
        share_encoder: bool = True,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = True,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        action_parameter_sizes: Sequence[int] | None = None,
    ):
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            ortho_init,
            log_std_init,
            share_encoder,
            features_extractor_class,
            features_extractor_kwargs,
            share_features_extractor,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            action_parameter_sizes,
        )
