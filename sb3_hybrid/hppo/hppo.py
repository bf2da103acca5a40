"""Hybrid PPO (H-PPO) for parameterized action spaces."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from sb3_hybrid.common.buffers import (
    HybridDictRolloutBuffer,
    HybridRolloutBuffer,
    HybridRolloutBufferSamples,
    rollout_action_space,
)
from sb3_hybrid.common.masks import check_action_masks, get_action_masks, is_masking_supported
from sb3_hybrid.common.prediction import HybridPredictMixin
from sb3_hybrid.common.spaces import (
    HybridActionHeads,
    hybrid_action_heads,
    is_multi_discrete_hybrid,
    resolve_parameter_sizes,
)
from sb3_hybrid.hppo.policies import HybridActorCriticPolicy, MlpPolicy, MultiInputPolicy

SelfHPPO = TypeVar("SelfHPPO", bound="HPPO")


class HPPO(HybridPredictMixin, OnPolicyAlgorithm):
    """
    Hybrid Proximal Policy Optimization (H-PPO) for hybrid (parameterized) action spaces.

    Paper: Fan, Su, Zhang, Zhang and Zhou, "Hybrid Actor-Critic Reinforcement Learning in Parameterized Action Space"
    (IJCAI 2019), https://arxiv.org/abs/1903.01344. PPO: Schulman et al. (2017), https://arxiv.org/abs/1707.06347.

    A discrete actor (a categorical over k, masked where the env defines ``action_masks()``) and a continuous actor
    (a Gaussian over the scaled parameters of all K actions, of which only the taken action's ``x_k`` enters the
    log-probability) share a state encoder by default (``policy_kwargs=dict(share_encoder=False)`` separates them);
    one critic V(s) gives GAE advantages for both. Each actor has PPO's clipped objective with its own ratio,
    ``pi_d(k|s) / pi_d_old(k|s)`` and ``pi_c(x_k|s) / pi_c_old(x_k|s)``, and its own entropy bonus.

    The action space is any form of :mod:`sb3_hybrid.common.spaces` (flat with a layout, nested, per-action Boxes) or
    ``Tuple((MultiDiscrete(nvec), Box(P)))`` (one categorical per entry of ``nvec``, all P parameters shared).
    Parameters are sampled unbounded in the scaled space ``[-1, 1]`` and clipped to the bounds only when sent to the
    env, as SB3's PPO clips a Box action (the buffer keeps the unclipped sample, so the log-probabilities stay exact).
    ``predict`` answers in the env's form: one action for one observation, a list of per-env actions for a batch.

    :param policy: the policy model to use (``"MlpPolicy"``, ``"MultiInputPolicy"``, or a class)
    :param env: the environment to learn from (if registered in Gymnasium, can be str; ``None`` when loading)
    :param learning_rate: learning rate (a float or a schedule of the remaining progress)
    :param n_steps: steps per env per update (the rollout buffer holds ``n_steps * n_envs`` steps)
    :param batch_size: minibatch size
    :param n_epochs: number of epochs over each rollout
    :param gamma: discount factor
    :param gae_lambda: GAE lambda (bias/variance trade-off of the advantage)
    :param clip_range: clipping parameter of both heads' ratios (a float or a schedule)
    :param clip_range_parameters: clipping parameter of the continuous head's ratio; ``None`` uses ``clip_range``
    :param clip_range_vf: clipping parameter of the value function (``None``: no clipping), as SB3's PPO
    :param normalize_advantage: whether to normalise the advantages per minibatch
    :param ent_coef: entropy coefficient of the discrete head
    :param parameter_ent_coef: entropy coefficient of the continuous head; ``None`` uses ``ent_coef``
    :param vf_coef: value function coefficient of the loss
    :param max_grad_norm: maximum norm of the gradient (clipping)
    :param target_kl: stop an update's epochs early when the approximate KL of the joint policy exceeds
        ``1.5 * target_kl`` (``None``: no limit)
    :param handle_timeout_termination: bootstrap the value of the last state of an episode cut by a time limit (the
        info's ``TimeLimit.truncated``), as SB3's PPO always does; ``False`` treats a time-out as the end of the task (for envs
        whose reward on success already pays what staying at the goal until the time limit would earn, as the peg envs)
    :param action_parameter_sizes: the parameter layout, one size per discrete action; ``None`` reads the env
        attribute ``action_parameter_sizes``, or infers an equal split
    :param rollout_buffer_class: rollout buffer class; ``None`` picks the plain or the Dict hybrid buffer
    :param rollout_buffer_kwargs: keyword arguments for the rollout buffer
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments for the policy on creation (``net_arch``, ``share_encoder``, ...)
    :param verbose: verbosity level: 0 no output, 1 info, 2 debug
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: HybridActorCriticPolicy  # type: ignore[assignment]
    rollout_buffer: HybridRolloutBuffer
    heads: HybridActionHeads

    def __init__(
        self,
        policy: str | type[HybridActorCriticPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_parameters: float | Schedule | None = None,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        parameter_ent_coef: float | None = None,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        target_kl: float | None = None,
        handle_timeout_termination: bool = True,
        action_parameter_sizes: Sequence[int] | None = None,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,  # type: ignore[arg-type]
            env,  # type: ignore[arg-type]
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=False,
            sde_sample_freq=-1,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            device=device,
            seed=seed,
            _init_setup_model=False,
            # Checked by hybrid_action_heads in _setup_model, which names what is wrong.
            supported_action_spaces=None,
        )
        if normalize_advantage and batch_size <= 1:
            raise ValueError("`batch_size` must be greater than 1 to normalize the advantages (see SB3's PPO)")
        if self.env is not None and batch_size > self.n_steps * self.env.num_envs:
            raise ValueError(f"`batch_size` ({batch_size}) is larger than the rollout ({self.n_steps * self.env.num_envs})")
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.clip_range = clip_range
        self.clip_range_parameters = clip_range_parameters
        self.clip_range_vf = clip_range_vf
        self.normalize_advantage = normalize_advantage
        self.parameter_ent_coef = parameter_ent_coef
        self.target_kl = target_kl
        self.handle_timeout_termination = handle_timeout_termination
        self.action_parameter_sizes = None if action_parameter_sizes is None else tuple(action_parameter_sizes)
        if _init_setup_model:
            self._setup_model()

    def _resolve_heads(self) -> HybridActionHeads:
        sizes = resolve_parameter_sizes(self.env, self.action_parameter_sizes)
        # A MultiDiscrete part has no layout: one the env declares is ignored, one passed here is refused by the heads.
        return hybrid_action_heads(
            self.action_space, self.action_parameter_sizes if is_multi_discrete_hybrid(self.action_space) else sizes
        )

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.heads = self._resolve_heads()
        if self.heads.form is not None:
            self.action_parameter_sizes = self.heads.form.layout.parameter_sizes
        if self.rollout_buffer_class is None:
            dict_obs = isinstance(self.observation_space, spaces.Dict)
            self.rollout_buffer_class = HybridDictRolloutBuffer if dict_obs else HybridRolloutBuffer
        self.rollout_buffer = self.rollout_buffer_class(  # type: ignore[assignment, call-arg]
            self.n_steps,
            self.observation_space,  # type: ignore[arg-type]
            rollout_action_space(self.heads.n_heads, self.heads.n_parameters),
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs,
            mask_size=self.heads.mask_size,
            **self.rollout_buffer_kwargs,
        )
        policy_kwargs = dict(self.policy_kwargs)
        given = policy_kwargs.pop("action_parameter_sizes", None)
        if given is not None and tuple(given) != self.action_parameter_sizes:
            raise ValueError("Pass action_parameter_sizes to HPPO(...) directly, not through policy_kwargs")
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            action_parameter_sizes=self.action_parameter_sizes if self.heads.form is not None else None,
            **policy_kwargs,
        )
        self.policy = self.policy.to(self.device)
        self.clip_range_schedule = FloatSchedule(self.clip_range)
        self.clip_range_parameters_schedule = FloatSchedule(
            self.clip_range if self.clip_range_parameters is None else self.clip_range_parameters
        )
        self.clip_range_vf_schedule = None if self.clip_range_vf is None else FloatSchedule(self.clip_range_vf)

    def _masks(self, env: VecEnv, masked: bool) -> np.ndarray | None:
        """The current masks of every env, validated, or ``None`` when the env defines no ``action_masks()``."""
        if not masked:
            return None
        return check_action_masks(get_action_masks(env), self.heads.discrete_sizes, env.num_envs)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """Collect ``n_rollout_steps`` steps per env with the current policy (masked where the env gives masks) into
        the rollout buffer, as SB3's PPO does.

        :param env: the training environment
        :param callback: callback called at each step (and at the start and end of the rollout)
        :param rollout_buffer: the :class:`~sb3_hybrid.common.buffers.HybridRolloutBuffer` to fill
        :param n_rollout_steps: number of steps to collect per env
        :return: whether the rollout was completed (a callback may stop it)
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert isinstance(rollout_buffer, (HybridRolloutBuffer, HybridDictRolloutBuffer))
        self.policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        dones = np.zeros(env.num_envs, dtype=bool)
        new_obs = self._last_obs
        masked = is_masking_supported(env)  # once per rollout: the env does not change within one
        while n_steps < n_rollout_steps:
            masks = self._masks(env, masked)
            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]
                mask_tensor = None if masks is None else th.as_tensor(masks, device=self.device)
                discrete, parameters, values, log_d, log_c = self.policy(obs_tensor, action_masks=mask_tensor)
            discrete_np = discrete.cpu().numpy()
            scaled = parameters.cpu().numpy()
            env_parameters = np.clip(self.heads.unscale(np.clip(scaled, -1.0, 1.0)), self.heads.low, self.heads.high)
            env_actions = [
                self.heads.to_env(k, x.astype(np.float32)) for k, x in zip(discrete_np, env_parameters, strict=True)
            ]
            new_obs, rewards, dones, infos = env.step(env_actions)  # type: ignore[arg-type, assignment]
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            # Bootstrap through time-outs, as SB3's PPO does.
            for idx, done in enumerate(dones if self.handle_timeout_termination else ()):
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    terminal_obs = self.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with th.no_grad():
                        terminal_value = self.policy.predict_values(terminal_obs)[0]  # type: ignore[arg-type]
                    rewards[idx] += self.gamma * terminal_value
            rows = np.concatenate([discrete_np.astype(np.float32), scaled.astype(np.float32)], axis=1)
            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                rows,
                rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                values,
                log_d,
                log_c,
                masks,
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))  # type: ignore[arg-type]
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def compute_loss(
        self,
        rollout_data: HybridRolloutBufferSamples,
        clip_range: float,
        clip_range_parameters: float,
        clip_range_vf: float | None,
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """The HPPO loss on one minibatch, and its parts (detached) for logging.

        ``loss = L_clip(r_d) + L_clip(r_c) - ent_coef H_d - parameter_ent_coef H_c + vf_coef (V - R)^2`` with
        ``L_clip(r) = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A))`` for each head's ratio ``r``, the advantages ``A``
        normalised per minibatch (``normalize_advantage``) and the value clipped as SB3's PPO (``clip_range_vf``).

        :param rollout_data: the minibatch
        :param clip_range: epsilon of the discrete head's ratio
        :param clip_range_parameters: epsilon of the continuous head's ratio
        :param clip_range_vf: clip of the value's change, or ``None``
        """
        n_heads = self.heads.n_heads
        discrete = rollout_data.actions[:, :n_heads].round().long()
        parameters = rollout_data.actions[:, n_heads:]
        values, log_d, log_c, entropy_d, entropy_c = self.policy.evaluate_actions(
            rollout_data.observations, discrete, parameters, rollout_data.action_masks
        )
        values = values.flatten()
        advantages = rollout_data.advantages
        if self.normalize_advantage and len(advantages) > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

        def clipped_surrogate(log_prob: th.Tensor, old_log_prob: th.Tensor, epsilon: float) -> tuple[th.Tensor, th.Tensor]:
            ratio = th.exp(log_prob - old_log_prob)
            loss = -th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - epsilon, 1 + epsilon)).mean()
            return loss, th.mean((th.abs(ratio - 1) > epsilon).float())

        policy_loss_d, clip_fraction_d = clipped_surrogate(log_d, rollout_data.old_log_prob, clip_range)
        policy_loss_c, clip_fraction_c = clipped_surrogate(log_c, rollout_data.old_parameter_log_prob, clip_range_parameters)
        if clip_range_vf is None:
            values_pred = values
        else:
            values_pred = rollout_data.old_values + th.clamp(values - rollout_data.old_values, -clip_range_vf, clip_range_vf)
        value_loss = F.mse_loss(rollout_data.returns, values_pred)
        entropy_loss_d = -th.mean(entropy_d)
        entropy_loss_c = -th.mean(entropy_c)
        parameter_ent_coef = self.ent_coef if self.parameter_ent_coef is None else self.parameter_ent_coef
        loss = (
            policy_loss_d
            + policy_loss_c
            + self.ent_coef * entropy_loss_d
            + parameter_ent_coef * entropy_loss_c
            + self.vf_coef * value_loss
        )
        with th.no_grad():
            log_ratio = (log_d - rollout_data.old_log_prob) + (log_c - rollout_data.old_parameter_log_prob)
            approx_kl = th.mean((th.exp(log_ratio) - 1) - log_ratio)
        parts = {
            "discrete_policy_loss": policy_loss_d.detach(),
            "parameter_policy_loss": policy_loss_c.detach(),
            "value_loss": value_loss.detach(),
            "discrete_entropy_loss": entropy_loss_d.detach(),
            "parameter_entropy_loss": entropy_loss_c.detach(),
            "discrete_clip_fraction": clip_fraction_d,
            "parameter_clip_fraction": clip_fraction_c,
            "approx_kl": approx_kl,
        }
        return loss, parts

    def train(self) -> None:
        """Update the policy on the collected rollout: ``n_epochs`` passes of minibatches of ``batch_size``."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range_schedule(self._current_progress_remaining)
        clip_range_parameters = self.clip_range_parameters_schedule(self._current_progress_remaining)
        clip_range_vf = (
            None if self.clip_range_vf_schedule is None else self.clip_range_vf_schedule(self._current_progress_remaining)
        )
        logs: dict[str, list[float]] = {}
        continue_training = True
        loss = th.zeros(())
        for epoch in range(self.n_epochs):
            approx_kls = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                loss, parts = self.compute_loss(rollout_data, clip_range, clip_range_parameters, clip_range_vf)  # type: ignore[arg-type]
                # One host read for all the parts, not one per part.
                for name, value in zip(parts, th.stack(list(parts.values())).tolist(), strict=True):
                    logs.setdefault(name, []).append(value)
                approx_kls.append(logs["approx_kl"][-1])
                if self.target_kl is not None and approx_kls[-1] > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kls[-1]:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())
        for name, values in logs.items():
            self.logger.record(f"train/{name}", float(np.mean(values)))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/std", th.exp(self.policy.log_std).mean().item() if self.policy.log_std.numel() else 0.0)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        self.logger.record("train/clip_range_parameters", clip_range_parameters)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def _predict_env_actions(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None
    ) -> tuple[list[Any], bool]:
        return self.policy._predict_env_actions(observation, deterministic, action_masks)

    def learn(
        self: SelfHPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "HPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHPPO:
        if self.n_steps * self.n_envs < self.batch_size:
            warnings.warn(f"The rollout ({self.n_steps * self.n_envs} steps) is smaller than batch_size={self.batch_size}")
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        # Rebuilt by _setup_model from the saved arguments.
        return [
            *super()._excluded_save_params(),
            "heads",
            "clip_range_schedule",
            "clip_range_parameters_schedule",
            "clip_range_vf_schedule",
        ]
