"""Twin-Smoothed Multi-Pass DQN and its MP-DQN / P-DQN configurations."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, LinearSchedule, get_parameters_by_name, update_learning_rate
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hybrid.common import fastpath
from sb3_hybrid.common.buffers import (
    enable_next_action_masks,
    encode_buffer_actions,
    hybrid_replay_buffer_class,
    split_buffer_actions,
    store_next_action_masks,
)
from sb3_hybrid.common.masks import INFO_MASK_KEY, check_action_masks, get_action_masks, is_masking_supported
from sb3_hybrid.common.overlap import OverlapMixin, check_overlap_settings
from sb3_hybrid.common.prediction import HybridPredictMixin
from sb3_hybrid.common.spaces import (
    FlatHybridAction,
    HybridActionForm,
    HybridActionLayout,
    hybrid_action_form,
    resolve_parameter_sizes,
)
from sb3_hybrid.common.utils import EpisodeLinearSchedule, clip_grad_norm_, episode_step_limit, soft_update
from sb3_hybrid.tsmpdqn.compiled import CompiledUpdatesMixin
from sb3_hybrid.tsmpdqn.fine_tuning import FineTuningMixin
from sb3_hybrid.tsmpdqn.policies import HybridCritic, HybridPolicy, MlpPolicy, MultiInputPolicy, ParameterActor
from sb3_hybrid.tsmpdqn.upgrade import upgrade_saved_parameters

SelfTSMPDQN = TypeVar("SelfTSMPDQN", bound="TSMPDQN")

#: an action inside the algorithm: ``(k, x)`` with the parameters of all K actions in x (see ``action_form``)
HybridAction = FlatHybridAction

#: algorithm arguments that configure the policy or its smoothing; they must not also be given in ``policy_kwargs``
_POLICY_ARGUMENTS = ("n_critics", "multi_pass", "parameter_bounding", "noise_clip", "action_parameter_sizes")


class TSMPDQN(FineTuningMixin, OverlapMixin, CompiledUpdatesMixin, HybridPredictMixin, OffPolicyAlgorithm):
    """
    Twin-Smoothed Multi-Pass Deep Q-Network (TS-MP-DQN) for hybrid (parameterized) action spaces.

    Paper: Zhang, Jin, Wang, Zhu and Tomizuka, "Learning Insertion Primitives with Discrete-Continuous
    Hybrid Action Space for Robotic Assembly Tasks" (ICRA 2022), section "Twin Smoothed MP-DQN" and
    Algorithm 1. It extends MP-DQN (Bester, James and Konidaris, 2019, https://arxiv.org/abs/1905.04388)
    with TD3's clipped double-Q learning and target policy smoothing (Fujimoto et al., 2018).

    An actor mu(s) gives the parameters of all K discrete actions; a multi-pass Q-network evaluates
    Q(s, k, x_k) for every k in one batched forward. Two Q-networks; the target is
    ``r + gamma (1 - d) min_i max_k Q'_i(s', k, x'_k(s'))`` with ``x'`` the smoothed target-actor output;
    the actor minimises ``-sum_k Q_1(s, k, x_k(s))``. Acting is epsilon-greedy over k at smoothed
    parameters. Parameters are smoothed in the scaled space [-1, 1], where the paper's sigma = 0.2 and
    c = e^-2 are read.

    The action space is ``Tuple((Discrete(K), Box(low, high, (P,))))`` with a declared layout,
    ``Tuple((Discrete(K), Tuple((Box_0, ..., Box_{K-1}))))`` or ``Tuple((Discrete(K), Box_0, ..., Box_{K-1}))``;
    see :mod:`sb3_hybrid.common.spaces`. Inside, every form is the flat ``(k, x)``; ``model.action_form``
    converts, and ``predict`` returns actions in the env's own form: one for one observation, a list of
    per-env actions for a batch.

    :param policy: the policy model to use (``"MlpPolicy"``, ``"MultiInputPolicy"``, or a class)
    :param env: the environment to learn from (if registered in Gymnasium, can be str; ``None`` when loading)
    :param learning_rate: learning rate of the Q-networks (a float or a schedule of the remaining progress)
    :param actor_learning_rate: learning rate of the actor (float or schedule); the reference MP-DQN code
        uses a rate ten times smaller than the Q-network's
    :param buffer_size: size of the replay buffer (paper: 10,000)
    :param learning_starts: how many steps to collect (uniformly random actions) before learning starts
    :param batch_size: minibatch size of each gradient step (paper: 128)
    :param tau: soft update coefficient of all target networks (between 0 and 1)
    :param gamma: discount factor (paper: 0.95)
    :param train_freq: update the model every ``train_freq`` steps, or ``(n, "step" | "episode")``
    :param gradient_steps: gradient steps after each rollout; -1 as many as environment steps collected
    :param replay_buffer_class: replay buffer class; ``None`` picks the plain, n-step or Dict one; SB3's
        own classes (including ``HerReplayBuffer``) are mapped to their hybrid-action versions
    :param replay_buffer_kwargs: keyword arguments for the replay buffer
    :param optimize_memory_usage: memory-efficient replay buffer variant (see SB3)
    :param n_steps: n-step returns when > 1 (uses the n-step buffer)
    :param exploration_fraction: fraction of the training over which epsilon decays linearly
    :param exploration_initial_eps: initial epsilon of the epsilon-greedy choice of k
    :param exploration_final_eps: final epsilon
    :param policy_noise_initial: standard deviation sigma of the smoothing noise at the first episode, in
        scaled units (paper: 0.2)
    :param policy_noise_final: sigma at the end of the decay (paper: 0)
    :param policy_noise_decay_episodes: episodes over which sigma decays linearly, whatever the budget (the paper's
        form: 10,000 trajectories); ``None`` (default): the decay follows the budget, see
        ``policy_noise_decay_fraction``. Models saved before the fraction existed hold an integer here and keep
        their absolute schedule when loaded
    :param policy_noise_decay_fraction: used when ``policy_noise_decay_episodes`` is ``None``: the fraction of each
        ``learn()`` budget over which sigma decays, as ``exploration_fraction`` is for epsilon, counted in
        episodes-equivalent: sigma reaches ``policy_noise_final`` after ``fraction * total_timesteps / H``
        episodes, with H the env's episode limit (``spec.max_episode_steps``, or an integer ``max_steps``
        attribute as the peg envs have). The decay still counts episodes, as the paper's does, so episodes cut
        short by successes make it end sooner within the budget; 1.0 at 200,000 steps and H = 20 is the paper's
        10,000 trajectories, at 30,000 steps 1,500 episodes. For an env without an episode limit the fraction
        counts timesteps (the progress of ``learn()``). With ``reset_num_timesteps=False`` the budget is the
        total count, as SB3's progress is
    :param noise_clip: clip c of the smoothing noise, scaled units (paper: e^-2)
    :param target_policy_noise: sigma of the smoothing noise in the Q target; ``None`` uses the decaying
        acting sigma, as the paper does (TD3 instead keeps a constant 0.2)
    :param smooth_actor_loss: whether the actor loss evaluates Q at smoothed parameters (the paper's
        equation for L_theta uses the smoothed x) or at the plain actor output
    :param random_parameters_on_explore: when epsilon picks a random k, also draw all parameters uniformly
        (what the reference MP-DQN code does without Ornstein-Uhlenbeck noise); the paper keeps the
        actor's smoothed parameters
    :param n_critics: number of Q-networks (2: twin; 1: MP-DQN)
    :param multi_pass: multi-pass Q-networks (MP-DQN) or a single pass over the joint parameters (P-DQN)
    :param parameter_bounding: how the actor keeps parameters in bounds: ``"tanh"`` (squashing) or
        ``"inverting_gradients"`` (Hausknecht and Stone, 2016, as in the reference MP-DQN code)
    :param policy_delay: the actor and the targets are updated every ``policy_delay`` Q updates (paper: 1)
    :param max_grad_norm: maximum norm of the gradients of each network (clipping): the actor and every Q-network
        are clipped separately, each as :func:`torch.nn.utils.clip_grad_norm_` would clip it alone
    :param action_parameter_sizes: the parameter layout, one size per discrete action; ``None`` reads the
        env attribute ``action_parameter_sizes``, or infers an equal split
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments for the policy on creation (``net_arch`` etc.)
    :param verbose: verbosity level: 0 no output, 1 info, 2 debug
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param fine_tune_actor_steps: when > 0 on a trained model, the next ``learn(n)`` is the paper's second
        transfer strategy, :func:`sb3_hybrid.fine_tune` with ``n - fine_tune_actor_steps`` critic steps (its
        first ``fine_tune_actor_steps`` env steps train a fresh actor against frozen Q-networks); it is reset
        to 0 when that run starts. Meant for RL Zoo, which loads ``-i model.zip`` with the hyperparameters
    :param compile_updates: run the gradient step's no-grad tensor work on the Q-networks (the Q target, the
        hand-written passes of the Q regression and of the actor loss's dQ/dx) through :func:`torch.compile`
        (the actor's own passes stay eager); the first ``train`` call compiles it (seconds, and a C++ compiler is
        needed on CPU), which pays only in long runs
    :param overlap_env_steps: run each env step concurrently with the gradient steps that follow it (in the env's
        process with a SubprocVecEnv, else in a background thread), so they sample the replay buffer one transition
        behind; needs ``train_freq`` in steps; see :mod:`sb3_hybrid.common.overlap`
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: HybridPolicy
    actor: ParameterActor
    actor_target: ParameterActor
    critic: HybridCritic
    critic_target: HybridCritic
    layout: HybridActionLayout
    action_form: HybridActionForm

    def __init__(
        self,
        policy: str | type[HybridPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 10_000,
        learning_starts: int = 128,
        batch_size: int = 128,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        policy_noise_initial: float = 0.2,
        policy_noise_final: float = 0.0,
        policy_noise_decay_episodes: int | None = None,
        policy_noise_decay_fraction: float = 1.0,
        noise_clip: float = float(np.exp(-2.0)),
        target_policy_noise: float | None = None,
        smooth_actor_loss: bool = True,
        random_parameters_on_explore: bool = False,
        n_critics: int = 2,
        multi_pass: bool = True,
        parameter_bounding: str = "tanh",
        policy_delay: int = 1,
        max_grad_norm: float = 10.0,
        action_parameter_sizes: Sequence[int] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        fine_tune_actor_steps: int = 0,
        compile_updates: bool = False,
        overlap_env_steps: bool = False,
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            # Checked by hybrid_action_layout in _setup_model, which names what is wrong.
            supported_action_spaces=None,
            support_multi_env=True,
        )
        self.actor_learning_rate = actor_learning_rate
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.policy_noise_initial = policy_noise_initial
        self.policy_noise_final = policy_noise_final
        if not (math.isfinite(policy_noise_decay_fraction) and policy_noise_decay_fraction >= 0):
            raise ValueError(f"policy_noise_decay_fraction must be finite and >= 0, got {policy_noise_decay_fraction}")
        self.policy_noise_decay_episodes = policy_noise_decay_episodes
        self.policy_noise_decay_fraction = policy_noise_decay_fraction
        self.noise_clip = noise_clip
        self.target_policy_noise = target_policy_noise
        self.smooth_actor_loss = smooth_actor_loss
        self.random_parameters_on_explore = random_parameters_on_explore
        self.n_critics = n_critics
        self.multi_pass = multi_pass
        self.parameter_bounding = parameter_bounding
        self.policy_delay = policy_delay
        self.max_grad_norm = max_grad_norm
        self.action_parameter_sizes = None if action_parameter_sizes is None else tuple(action_parameter_sizes)
        # Current values of the two exploration schedules, updated after every env step.
        self.exploration_rate = exploration_initial_eps
        self.policy_noise = policy_noise_initial
        self._init_fine_tuning(fine_tune_actor_steps)
        self._init_compiled_updates(compile_updates)
        self._init_overlap(overlap_env_steps)

        if _init_setup_model:
            self._setup_model()

    def _resolve_action_form(self) -> HybridActionForm:
        return hybrid_action_form(self.action_space, resolve_parameter_sizes(self.env, self.action_parameter_sizes))

    def _policy_construction_kwargs(self) -> dict[str, Any]:
        own = {name: getattr(self, name) for name in _POLICY_ARGUMENTS}
        clashes = [name for name in _POLICY_ARGUMENTS if name in self.policy_kwargs and self.policy_kwargs[name] != own[name]]
        if clashes:
            raise ValueError(f"Pass {clashes} to {type(self).__name__}(...) directly, not through policy_kwargs")
        # The noise clip goes with sigma to every smoothing call, and the layout inside the form the algorithm built.
        user = {name: value for name, value in self.policy_kwargs.items() if name not in _POLICY_ARGUMENTS}
        return {
            **user,
            "n_critics": self.n_critics,
            "multi_pass": self.multi_pass,
            "parameter_bounding": self.parameter_bounding,
            "action_form": self.action_form,
        }

    def _setup_model(self) -> None:
        # Built once, here, and handed down: the policy takes the form, the actor and the critic its layout. Rebuilt
        # from the saved action space on load, so a model loaded without an env acts in the env's form.
        self.action_form = self._resolve_action_form()
        self.layout = self.action_form.layout
        self.action_parameter_sizes = self.layout.parameter_sizes
        # SB3's own buffers size their actions from the action space, which a Tuple does not have.
        self.replay_buffer_class = hybrid_replay_buffer_class(
            self.replay_buffer_class, self.replay_buffer_kwargs, self.observation_space, self.n_steps, self.gamma
        )
        if self.replay_buffer is None and issubclass(self.replay_buffer_class, HerReplayBuffer) and self.env is None:
            raise ValueError("HerReplayBuffer needs an environment")
        # SB3 builds the policy from policy_kwargs; for that call they also carry the algorithm's own arguments, so
        # that what is saved stays what the user passed (the arguments are saved as the algorithm's attributes).
        user_policy_kwargs = self.policy_kwargs
        self.policy_kwargs = self._policy_construction_kwargs()
        try:
            with warnings.catch_warnings():
                # The class is already resolved above (and a user's custom class warned about): not SB3's case.
                warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored because a custom", category=UserWarning)
                super()._setup_model()
        finally:
            self.policy_kwargs = user_policy_kwargs
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        self._create_aliases()
        self._build_schedules()
        if self.overlap_env_steps:
            check_overlap_settings(self.train_freq)

    def _build_schedules(self) -> None:
        """The two exploration schedules, from the current ``exploration_*`` and ``policy_noise_*`` attributes: epsilon
        over the progress of a learn() call, the smoothing sigma over episodes (``_on_step`` advances both)."""
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        self.policy_noise_schedule = self._make_policy_noise_schedule()

    def _make_policy_noise_schedule(self) -> EpisodeLinearSchedule | LinearSchedule:
        """sigma's schedule: an :class:`EpisodeLinearSchedule` (called with the episode count), or, for a
        budget-relative decay on an env without an episode limit, a :class:`LinearSchedule` of the progress."""
        initial, final = self.policy_noise_initial, self.policy_noise_final
        if self.policy_noise_decay_episodes is not None:
            return EpisodeLinearSchedule(initial, final, self.policy_noise_decay_episodes)
        fraction = self.policy_noise_decay_fraction
        if self._total_timesteps <= 0:
            # No learn() budget yet: the initial sigma, until _setup_learn builds the schedule of the call's budget.
            return EpisodeLinearSchedule(initial, final, math.inf)
        horizon = episode_step_limit(self.env) if self.env is not None else None
        if horizon is None:
            if fraction <= 0:
                return EpisodeLinearSchedule(initial, final, 0)
            return LinearSchedule(initial, final, fraction)
        return EpisodeLinearSchedule(initial, final, fraction * self._total_timesteps / horizon)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        # Masks are read only from an env that defines action_masks(); without one nothing below runs.
        self._use_action_masks = is_masking_supported(self.env)
        if self._use_action_masks:
            if self.overlap_env_steps:
                raise NotImplementedError("Action masks are not supported with overlap_env_steps=True")
            assert self.replay_buffer is not None
            enable_next_action_masks(self.replay_buffer, self.layout.n_discrete)
        total_timesteps, callback = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        # A budget-relative sigma decay spans this call's budget (SB3's total count when the count continues).
        self.policy_noise_schedule = self._make_policy_noise_schedule()
        return total_timesteps, callback

    def _target_update_tensors(self) -> tuple[list[th.Tensor], list[th.Tensor]]:
        """The (source, target) tensors that a soft update averages: the critics' only while they are not frozen."""
        networks: list[tuple[th.nn.Module, th.nn.Module]] = [(self.actor, self.actor_target)]
        if not self.critics_frozen:
            networks.insert(0, (self.critic, self.critic_target))
        pairs = {
            id(target): (source, target)
            for source_net, target_net in networks
            for source, target in zip(source_net.parameters(), target_net.parameters(), strict=True)
        }
        # Keyed by target: a features extractor shared by actor and critic is averaged once, not twice.
        sources, targets = zip(*pairs.values(), strict=True)
        return list(sources), list(targets)

    def _update_targets(self, tensors: tuple[list[th.Tensor], list[th.Tensor]] | None = None) -> None:
        sources, targets = self._target_update_tensors() if tensors is None else tensors
        soft_update(sources, targets, self.tau)
        # Running statistics (batch norm) are copied, as SB3's TD3 does.
        soft_update(self._batch_norm_stats, self._batch_norm_stats_target, 1.0)

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.actor_target = self.policy.actor_target
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self.__dict__.pop("_train_tensors", None)
        self._batch_norm_stats = get_parameters_by_name(self.critic, ["running_"]) + get_parameters_by_name(
            self.actor, ["running_"]
        )
        self._batch_norm_stats_target = get_parameters_by_name(self.critic_target, ["running_"]) + get_parameters_by_name(
            self.actor_target, ["running_"]
        )

    def _on_step(self) -> None:
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        schedule = self.policy_noise_schedule
        if isinstance(schedule, EpisodeLinearSchedule):
            self.policy_noise = schedule(self._episode_num)
        else:
            self.policy_noise = schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)
        self.logger.record("rollout/policy_noise", self.policy_noise)

    def _random_action(self, mask: np.ndarray | None = None) -> HybridAction:
        # Drawn from the env's own space (seeded with the model; each per-action Box within its bounds), then flat.
        k, x = self.action_form.to_flat(self.action_space.sample())
        if mask is None:
            return k, x
        # A valid k only, drawn from the Discrete part's own generator.
        return int(self.action_space.spaces[0].sample(mask=mask.astype(np.int8))), x  # type: ignore[attr-defined]

    def _explore(self, action: HybridAction, mask: np.ndarray | None = None) -> HybridAction:
        if np.random.rand() >= self.exploration_rate:
            return action
        if self.random_parameters_on_explore:
            return self._random_action(mask)
        if mask is not None:
            return int(np.random.choice(np.flatnonzero(mask))), action[1]
        return int(np.random.randint(self.layout.n_discrete)), action[1]

    def _predict_flat(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None = None
    ) -> tuple[list[HybridAction], bool]:
        """The policy's flat actions, smoothed with the current sigma and epsilon-greedy over k unless deterministic,
        and whether it was a batch; with ``action_masks`` every choice of k (greedy and random) is a valid one."""
        if action_masks is not None:
            return self._predict_flat_masked(observation, deterministic, action_masks)
        if deterministic:
            return self.policy.predict_flat(observation)
        actions, vectorized_env = self.policy.predict_flat(observation, self.policy_noise, self.noise_clip)
        if self.exploration_rate <= 0:
            return actions, vectorized_env
        return [self._explore(a) for a in actions], vectorized_env

    def _predict_flat_masked(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray
    ) -> tuple[list[HybridAction], bool]:
        if deterministic:
            return self.policy.predict_flat(observation, action_masks=action_masks)
        actions, vectorized_env = self.policy.predict_flat(
            observation, self.policy_noise, self.noise_clip, action_masks=action_masks
        )
        masks = check_action_masks(action_masks, (self.layout.n_discrete,), len(actions))
        if self.exploration_rate <= 0:
            return actions, vectorized_env
        return [self._explore(a, m) for a, m in zip(actions, masks, strict=True)], vectorized_env

    def _env_action_masks(self) -> np.ndarray | None:
        """The masks of the training envs' current states, or ``None`` when they define no ``action_masks()``."""
        if not self.__dict__.get("_use_action_masks", False):
            return None
        assert self.env is not None
        return check_action_masks(get_action_masks(self.env), (self.layout.n_discrete,), self.env.num_envs)

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self.__dict__.get("_use_action_masks", False):
            store_next_action_masks(replay_buffer, self._next_action_masks(dones, infos))
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _next_action_masks(self, dones: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        """The masks of the states each env's step ended in: the env's current masks, except where an episode ended
        (the env has reset): there the step's ``info["action_mask"]``; without it, all True (a terminal state is never
        bootstrapped, a time-out warns once)."""
        masks = self._env_action_masks()
        assert masks is not None
        masks = masks.copy()
        for i, done in enumerate(dones):
            if not done:
                continue
            if infos[i].get(INFO_MASK_KEY) is not None:
                masks[i] = check_action_masks(infos[i][INFO_MASK_KEY], (self.layout.n_discrete,), 1)[0]
                continue
            masks[i] = True
            if infos[i].get("TimeLimit.truncated", False) and not self.__dict__.get("_warned_timeout_mask", False):
                self._warned_timeout_mask = True
                warnings.warn(
                    f"An episode was truncated and the step's info has no {INFO_MASK_KEY!r}: the Q target bootstraps over "
                    f"all discrete actions of its last state. Put the last state's mask into info[{INFO_MASK_KEY!r}]."
                )
        return masks

    def _predict_env_actions(
        self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool, action_masks: np.ndarray | None
    ) -> tuple[list[Any], bool]:
        actions, vectorized_env = self._predict_flat(observation, deterministic, action_masks)
        return [self.action_form.to_env(k, x) for k, x in actions], vectorized_env

    def _sample_action(  # type: ignore[override]
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[list[Any], np.ndarray]:
        masks = self._env_action_masks()
        if self.num_timesteps < learning_starts:
            if masks is None:
                actions = [self._random_action() for _ in range(n_envs)]
            else:
                actions = [self._random_action(mask) for mask in masks]
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            actions, _ = self._predict_flat(self._last_obs, deterministic=False, action_masks=masks)  # type: ignore[arg-type]
        discrete = np.array([k for k, _ in actions])
        scaled = np.clip(self.layout.scale(np.stack([x for _, x in actions])), -1.0, 1.0)
        # The env steps with its own form; the buffer keeps the flat row.
        return [self.action_form.to_env(k, x) for k, x in actions], encode_buffer_actions(discrete, scaled)

    def _actor_output_gradient(self, observations: Any, parameters: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The gradient w.r.t. the actor's output ``parameters`` (B, P) of the paper's actor loss
        ``-mean_b sum_k Q_1(s, k, x_k(s))``, and that loss's value (for logging).

        Only dQ/dx is needed from the critic (not its weight gradients); the actor then carries this gradient
        back into its own weights.
        """
        noise_std = self.policy_noise if self.smooth_actor_loss else 0.0
        if self.parameter_bounding == "tanh":
            smoothed = self.policy.smooth(parameters, noise_std, self.noise_clip, clip=False)
            q_value, grad = self.critic.q1_parameter_gradient(observations, smoothed.clamp(-1.0, 1.0))
            # The smoothing clip to [-1, 1] passes the gradient only where it did not bind (as autograd's clamp).
            grad = grad * ((smoothed >= -1.0) & (smoothed <= 1.0))
            return -grad, -q_value
        # Inverting gradients: take dQ/dx at the unclipped output, then scale it by the room left to the
        # bound it points at (negative past the bound), so that x is pushed back rather than clipped.
        q_value, grad = self.critic.q1_parameter_gradient(
            observations, self.policy.smooth(parameters, noise_std, self.noise_clip, clip=False)
        )
        grad = th.where(grad > 0, grad * (1.0 - parameters) / 2.0, grad * (parameters + 1.0) / 2.0)
        # grad already carries the batch mean of q_sum: no mean over the batch here, or the step shrinks with it.
        return -grad, -q_value

    def _actor_backward(self, observations: Any, actor_parameters: Sequence[th.Tensor]) -> th.Tensor:
        """Replace the actor's gradients by those of the actor loss; return the loss's value.

        :param observations: the batch's observations
        :param actor_parameters: the actor's trainable tensors (the features extractor's too, when it has weights)
        """
        fastpath.zero_grad(self.actor.optimizer)
        if self.actor.manual_gradients:
            # The same matmuls as autograd's backward, without its graph.
            with th.no_grad():
                features = self.actor.extract_features(observations, self.actor.features_extractor)
            parameters, saved = fastpath.mlp_forward_saving(self.actor.mu, features)
            output_grad, objective = self._actor_output_gradient(observations, parameters)
            fastpath.mlp_backward_saved(self.actor.mu, saved, output_grad)
            return objective
        parameters = self.actor(observations)
        output_grad, objective = self._actor_output_gradient(observations, parameters.detach())
        parameters.backward(output_grad, inputs=actor_parameters)
        return objective

    @th.no_grad()
    def _q_target(
        self,
        rewards: th.Tensor,
        dones: th.Tensor,
        next_observations: Any,
        discounts: th.Tensor | float,
        noise_std: float,
        next_action_masks: th.Tensor | None = None,
    ) -> th.Tensor:
        """Clipped double-Q target ``r + discount (1 - d) min_i max_k Q'_i(s', k, x'_k(s'))``, shape (B, 1); with
        ``next_action_masks`` (B, K) the max runs over the valid actions of s' only."""
        next_parameters = self.policy.smooth(self.actor_target(next_observations), noise_std, self.noise_clip)
        # The max over k is taken inside each target network (n, B, K), then the minimum across networks.
        next_q_all = self.critic_target(next_observations, next_parameters)
        if next_action_masks is not None:
            next_q_all = next_q_all.masked_fill(~next_action_masks.to(th.bool).unsqueeze(0), -th.inf)
        next_q = next_q_all.amax(dim=2).amin(dim=0).unsqueeze(1)
        return rewards + (1 - dones) * discounts * next_q

    def train(self, gradient_steps: int, batch_size: int = 128) -> None:
        if self._train_ran_in_rollout():
            return  # learn()'s call after an overlapped rollout, whose gradient steps ran during its last env step
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.critic.optimizer])
        actor_learning_rate = self.actor_lr_schedule(self._current_progress_remaining)
        update_learning_rate(self.actor.optimizer, actor_learning_rate)
        self.logger.record("train/actor_learning_rate", actor_learning_rate)
        target_noise = self.policy_noise if self.target_policy_noise is None else self.target_policy_noise
        assert self.replay_buffer is not None
        q_target = self._q_target_function()

        # Made once, not per call: walking the modules for their parameters costs as much as a gradient step
        # (a network replaced by _create_aliases, or the critics frozen or unfrozen, makes them anew).
        cached = self.__dict__.get("_train_tensors")
        if cached is None or cached[0] != self.critics_frozen:
            cached = (self.critics_frozen, list(self.actor.parameters()), self._target_update_tensors())
            self.__dict__["_train_tensors"] = cached
        _, actor_parameters, target_tensors = cached
        # Losses are kept as tensors and read once after the loop: one host sync per call, not three per step.
        actor_losses, critic_losses, mean_qs = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            discrete, parameters = split_buffer_actions(replay_data.actions)

            if not self.critics_frozen:
                next_masks = getattr(replay_data, "next_action_masks", None)
                if next_masks is None:
                    target_q = q_target(
                        replay_data.rewards, replay_data.dones, replay_data.next_observations, discounts, target_noise
                    )
                else:
                    target_q = q_target(
                        replay_data.rewards,
                        replay_data.dones,
                        replay_data.next_observations,
                        discounts,
                        target_noise,
                        next_masks,
                    )
                fastpath.zero_grad(self.critic.optimizer)
                # The sum over networks of each network's MSE against the shared target, backpropagated.
                critic_loss, mean_q = self.critic.regression_backward(replay_data.observations, parameters, discrete, target_q)
                critic_losses.append(critic_loss)
                mean_qs.append(mean_q)
                self.critic.clip_grad_norm_(self.max_grad_norm)
                fastpath.optimizer_step(self.critic.optimizer)

            if self._n_updates % self.policy_delay == 0:
                actor_losses.append(self._actor_backward(replay_data.observations, actor_parameters))
                clip_grad_norm_([p.grad for p in actor_parameters if p.grad is not None], self.max_grad_norm)
                fastpath.optimizer_step(self.actor.optimizer)
                self._update_targets(target_tensors)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if critic_losses:
            self.logger.record("train/critic_loss", th.stack(critic_losses).mean().item())
            self.logger.record("train/mean_q", th.stack(mean_qs).mean().item())
        self.logger.record("train/policy_noise", self.policy_noise)
        if actor_losses:
            self.logger.record("train/actor_loss", th.stack(actor_losses).mean().item())

    def learn(
        self: SelfTSMPDQN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTSMPDQN:
        if self.fine_tune_actor_steps:
            # RL Zoo's route (``-i model.zip -params fine_tune_actor_steps:N``): the zoo only loads and calls learn.
            actor_steps = self._take_fine_tune_actor_steps(total_timesteps)
            assert self.env is not None, "learn() needs an environment"
            return self._fine_tune(
                self.env,
                actor_steps,
                total_timesteps - actor_steps,
                reset_actor=True,
                keep_replay_buffer=False,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        if self.overlap_env_steps:
            check_overlap_settings(self.train_freq)
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=self._with_critics_unfreeze(callback, reset_num_timesteps),
                log_interval=log_interval,
                tb_log_name=tb_log_name or type(self).__name__,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            # No thread outlives the run, and a stopped run leaves no skip for a later train() call.
            self._close_overlap()

    def set_parameters(
        self,
        load_path_or_dict: str | dict[str, th.Tensor],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        if isinstance(load_path_or_dict, dict):
            params: dict[str, Any] = dict(load_path_or_dict)
        else:
            params = load_from_zip_file(load_path_or_dict, device=device)[1] or {}
        super().set_parameters(upgrade_saved_parameters(params, self.policy), exact_match=exact_match, device=device)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "actor_target",
            "critic_target",
            "_batch_norm_stats",
            "_batch_norm_stats_target",
            "_compiled_q_target",
            "_train_tensors",
            "_overlap_runner",
            "_overlap_env",
            "_overlap_trained",
            "_use_action_masks",
            "_warned_timeout_mask",
            # Rebuilt by _setup_model from the saved policy_noise_* attributes.
            "policy_noise_schedule",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []


class MPDQN(TSMPDQN):
    """
    Multi-Pass Deep Q-Network (MP-DQN), the baseline of TS-MP-DQN: one multi-pass Q-network, no smoothing.

    Paper: Bester, James and Konidaris, "Multi-Pass Q-Networks for Deep Reinforcement Learning with
    Parameterised Action Spaces" (2019), https://arxiv.org/abs/1905.04388. This is :class:`TSMPDQN`
    configured as MP-DQN; every other argument is TSMPDQN's.

    :param policy: the policy model to use
    :param env: the environment to learn from
    :param n_critics: number of Q-networks (MP-DQN: 1)
    :param policy_noise_initial: smoothing noise at the start (MP-DQN: none)
    :param policy_noise_final: smoothing noise at the end (MP-DQN: none)
    :param random_parameters_on_explore: uniformly random parameters on epsilon steps, the only parameter
        exploration the reference MP-DQN has without Ornstein-Uhlenbeck noise
    :param kwargs: any other :class:`TSMPDQN` argument
    """

    def __init__(
        self,
        policy: str | type[HybridPolicy],
        env: GymEnv | str | None,
        n_critics: int = 1,
        policy_noise_initial: float = 0.0,
        policy_noise_final: float = 0.0,
        random_parameters_on_explore: bool = True,
        **kwargs: Any,
    ):
        super().__init__(
            policy,
            env,
            n_critics=n_critics,
            policy_noise_initial=policy_noise_initial,
            policy_noise_final=policy_noise_final,
            random_parameters_on_explore=random_parameters_on_explore,
            **kwargs,
        )


class PDQN(MPDQN):
    """
    Parameterized Deep Q-Network (P-DQN): as :class:`MPDQN` but the Q-network takes the joint parameter
    vector in a single pass, so every Q_k depends on every action's parameters.

    Paper: Xiong et al., "Parametrized Deep Q-Networks Learning: Reinforcement Learning with
    Discrete-Continuous Hybrid Action Space" (2018), https://arxiv.org/abs/1810.06394.

    :param policy: the policy model to use
    :param env: the environment to learn from
    :param multi_pass: P-DQN: ``False`` (one pass over the joint parameters)
    :param kwargs: any other :class:`MPDQN` / :class:`TSMPDQN` argument
    """

    def __init__(self, policy: str | type[HybridPolicy], env: GymEnv | str | None, multi_pass: bool = False, **kwargs: Any):
        super().__init__(policy, env, multi_pass=multi_pass, **kwargs)
