"""``predict()`` as every hybrid policy and algorithm answers it, and the base class of the algorithms' policies.

``predict`` takes SB3's arguments and sb3-contrib's ``action_masks`` (as ``MaskablePPO.predict`` does) and answers in
the env's form: one action for one observation, a list of per-env actions for a batch (what a VecEnv steps). What
differs between TSMPDQN, HPPO and their policies is only how the actions are drawn, which each writes as
:meth:`HybridPredictMixin._predict_env_actions`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_hybrid.common.masks import check_action_masks


class HybridPredictMixin:
    """``predict`` with action masks, for the hybrid algorithms and their policies (placed before SB3's base class)."""

    def _predict_env_actions(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None
    ) -> tuple[list[Any], bool]:
        """The actions in the env's form, one per observation, and whether the observation was a batch.

        :param observation: one observation, or a batch as a VecEnv gives it
        :param deterministic: what ``predict`` was given
        :param action_masks: one mask or a batch of masks, or ``None``
        """
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[Any, tuple[np.ndarray, ...] | None]:
        """Get one action for one observation, or a list of per-env actions for a batch, each in the env's form:
        ``(k, x)`` (flat), ``(k, (x_0, ..., x_{K-1}))`` (nested), ``(k, x_0, ..., x_{m-1})`` (per-action Boxes), or
        ``(choices, x)`` for ``Tuple((MultiDiscrete, Box))``, the parameters in the env's units ``[low, high]``.

        What ``deterministic`` means is the algorithm's: TSMPDQN's ``predict`` smooths the parameters with the current
        sigma and is epsilon-greedy over k unless it is set, its policy alone is always greedy at the actor's
        parameters; HPPO samples unless it is set, and then takes the most likely choices and the Gaussian's mean.

        :param observation: the input observation (one, or a batch as a VecEnv gives it)
        :param state: unused (no recurrent policies), returned unchanged
        :param episode_start: unused
        :param deterministic: take the most likely (greedy) actions, without exploration noise
        :param action_masks: one mask or a batch of masks over the discrete choices (``True``: valid; the masks of every
            head concatenated for a MultiDiscrete part), as sb3-contrib's MaskablePPO takes them: every discrete
            choice, greedy or random, is then a valid one
        :return: the action(s) and the (unchanged) state
        """
        actions, vectorized_env = self._predict_env_actions(observation, deterministic, action_masks)
        return (actions if vectorized_env else actions[0]), state


class HybridBasePolicy(HybridPredictMixin, BasePolicy):
    """The base of the hybrid policies: :meth:`predict` in the env's form with masks, the checks of its inputs, and
    the constructor arguments every hybrid policy has (set as attributes of the same names by the subclass)."""

    net_arch: Any
    activation_fn: type[th.nn.Module]
    share_features_extractor: bool
    action_parameter_sizes: tuple[int, ...] | None

    def _predict_inputs(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        action_masks: np.ndarray | None,
        head_sizes: tuple[int, ...],
    ) -> tuple[PyTorchObs, bool, th.Tensor | None]:
        """Switch to evaluation mode and return the observation as a tensor, whether it was a batch, and the masks
        checked against it as a tensor (``None`` without masks).

        :param observation: one observation, or a batch as a VecEnv gives it
        :param action_masks: one mask or a batch of masks (one per observation), or ``None``
        :param head_sizes: the number of choices of each discrete head
        """
        self.set_training_mode(False)
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "predict() got a tuple (obs, info): pass the observation only; `obs, info = env.reset()` is the "
                "Gymnasium API, `obs = vec_env.reset()` the VecEnv API"
            )
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        if action_masks is None:
            return obs_tensor, vectorized_env, None
        n = next(iter(obs_tensor.values())).shape[0] if isinstance(obs_tensor, dict) else obs_tensor.shape[0]
        masks = th.as_tensor(check_action_masks(action_masks, head_sizes, n), device=self.device)
        return obs_tensor, vectorized_env, masks

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            lr_schedule=self._dummy_schedule,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            share_features_extractor=self.share_features_extractor,
            action_parameter_sizes=self.action_parameter_sizes,
        )
        return data
