"""The fine-tuning run of TS-MP-DQN: the paper's second transfer strategy, as a mixin of the algorithm.

Its state (``critics_frozen``, the step at which the critics unfreeze, ``fine_tune_actor_steps``) is saved with the
model, so that a run saved in its actor-only phase resumes it. :func:`sb3_hybrid.fine_tune` is the public entry point
and documents the choices made; RL Zoo's route (``-params fine_tune_actor_steps:N``) goes through ``learn``.
"""

from __future__ import annotations

import numbers
from typing import Any, TypeVar

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hybrid.common.spaces import LAYOUT_ATTRIBUTE, HybridActionLayout, declared_parameter_sizes
from sb3_hybrid.tsmpdqn.policies import HybridPolicy, ParameterActor

__all__ = ["CriticsUnfreezeCallback", "FineTuningMixin", "step_count"]

SelfFineTuning = TypeVar("SelfFineTuning", bound="FineTuningMixin")


def step_count(value: Any, name: str) -> int:
    """``value`` as a number of env steps (>= 0), or a ``ValueError`` that names ``name``.

    :param value: an int, or a float with an integral value (RL Zoo's YAML files write counts as ``!!float 5e3``)
    :param name: the argument's name, for the error
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        count = int(value)
    elif isinstance(value, float) and value.is_integer():
        count = int(value)
    else:
        raise ValueError(f"{name} must be a whole number of env steps, got {value!r}")
    if count < 0:
        raise ValueError(f"{name} must be >= 0, got {count}")
    return count


class CriticsUnfreezeCallback(BaseCallback):
    """Ends the actor-only phase of a fine-tuning run: unfreezes the critics once ``num_timesteps`` passes
    the model's ``_critics_unfreeze_at``; logs ``train/critics_frozen`` (1 in the actor-only phase).

    :func:`sb3_hybrid.fine_tune` and ``TSMPDQN.learn`` add it themselves; there is no need to pass it.

    :param verbose: 1 prints the step at which the critics are unfrozen
    """

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, FineTuningMixin)
        unfreeze_at = model._critics_unfreeze_at
        # Strictly after: the gradient steps that follow env step `unfreeze_at` still belong to the actor phase.
        if model.critics_frozen and unfreeze_at is not None and model.num_timesteps > unfreeze_at:
            model.critics_frozen = False
            model._critics_unfreeze_at = None
            if self.verbose >= 1:
                print(f"fine_tune: critics unfrozen at step {model.num_timesteps}")
        self.logger.record("train/critics_frozen", float(model.critics_frozen))
        return True


class FineTuningMixin(OffPolicyAlgorithm):
    """Fine-tuning for an actor-critic hybrid algorithm: retrain the actor against frozen Q-networks, then train both.

    While ``critics_frozen`` is set, the algorithm's ``train`` must leave the Q-networks and their targets untouched.
    """

    policy: HybridPolicy
    actor: ParameterActor
    actor_target: ParameterActor
    actor_lr_schedule: Schedule
    layout: HybridActionLayout
    critics_frozen: bool
    fine_tune_actor_steps: int
    _critics_unfreeze_at: int | None

    def _init_fine_tuning(self, fine_tune_actor_steps: int) -> None:
        #: while True, ``train`` leaves the Q-networks and their targets untouched (no gradient step, no soft
        #: update) and trains the actor alone against the frozen Q_1: the first phase of :func:`sb3_hybrid.fine_tune`
        self.critics_frozen = False
        self.fine_tune_actor_steps = fine_tune_actor_steps
        #: ``num_timesteps`` after which a fine-tuning run unfreezes the critics (``None``: no such run pending);
        #: saved with the model, so that a run saved in its actor-only phase resumes correctly
        self._critics_unfreeze_at = None

    def _build_schedules(self) -> None:
        """Rebuild the exploration schedules from the model's attributes (the algorithm's own)."""
        raise NotImplementedError

    def reinitialise_actor(self) -> None:
        """New random weights for the actor, its target equal to them, and a new actor optimiser.

        The weights are loaded into the existing modules, so every alias (``model.actor``, ``model.policy.actor``)
        stays valid.
        """
        fresh = self.policy.make_actor().state_dict()
        self.actor.load_state_dict(fresh)
        self.actor_target.load_state_dict(fresh)
        self.actor.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
            self.actor.parameters(), lr=self.actor_lr_schedule(1.0), **self.policy._build_optimizer_kwargs()
        )

    def _fresh_replay_buffer(self) -> ReplayBuffer:
        # The same construction as _setup_model's, whose class and kwargs (n-step, HER) are already resolved.
        assert self.replay_buffer_class is not None
        kwargs = self.replay_buffer_kwargs.copy()
        if issubclass(self.replay_buffer_class, HerReplayBuffer):
            kwargs["env"] = self.env
        return self.replay_buffer_class(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            optimize_memory_usage=self.optimize_memory_usage,
            **kwargs,
        )

    def _take_fine_tune_actor_steps(self, total_timesteps: int) -> int:
        """Check and consume ``fine_tune_actor_steps`` for a ``learn(total_timesteps)`` call (RL Zoo's route), so
        that the saved model and any later ``learn`` continue plainly; return the actor-only phase length."""
        actor_steps = step_count(self.fine_tune_actor_steps, "fine_tune_actor_steps")
        if self._n_updates == 0:
            raise ValueError(
                f"fine_tune_actor_steps={actor_steps} fine-tunes a trained model, but this one has never been trained: "
                "load one (RL Zoo: `rl_zoo3 train ... -i path/to/model.zip -params fine_tune_actor_steps:N`)"
            )
        if total_timesteps < actor_steps:
            raise ValueError(
                f"fine_tune_actor_steps={actor_steps} is longer than the whole budget of {total_timesteps} steps "
                "(n_timesteps, or -n, counts both phases)"
            )
        self.fine_tune_actor_steps = 0
        return actor_steps

    def _with_critics_unfreeze(self, callback: MaybeCallback, reset_num_timesteps: bool) -> MaybeCallback:
        """``callback`` plus a :class:`CriticsUnfreezeCallback` when a fine-tuning run is in its actor-only phase.

        Called by ``learn``, so that a model saved in the actor-only phase and loaded again resumes it: with
        ``reset_num_timesteps=False`` the critics unfreeze at the same step as before; with ``True`` the count
        restarts at 0 and the actor-only steps that were left run first.
        """
        if not self.critics_frozen or self._critics_unfreeze_at is None:
            return callback
        if reset_num_timesteps:
            self._critics_unfreeze_at = max(0, self._critics_unfreeze_at - self.num_timesteps)
        callbacks: list[BaseCallback] = [CriticsUnfreezeCallback(verbose=self.verbose)]
        for item in callback if isinstance(callback, list) else [] if callback is None else [callback]:
            callbacks.append(item if isinstance(item, BaseCallback) else ConvertCallback(item))
        return CallbackList(callbacks)

    def _fine_tune(
        self: SelfFineTuning,
        env: GymEnv,
        actor_steps: int,
        critic_steps: int,
        reset_actor: bool,
        keep_replay_buffer: bool,
        **learn_kwargs: Any,
    ) -> SelfFineTuning:
        """The run behind :func:`sb3_hybrid.fine_tune`: check ``env``, switch to it, then one ``learn`` over both
        phases (its arguments in ``learn_kwargs``)."""
        vec_env = BaseAlgorithm._wrap_env(env, self.verbose)
        for what, new, old in (
            ("observation", vec_env.observation_space, self.observation_space),
            ("action", vec_env.action_space, self.action_space),
        ):
            if new != old:
                raise ValueError(
                    f"fine_tune: the new env's {what} space {new} differs from the model's {old}; transfer needs the "
                    "same spaces (all simulated peg ids share theirs)"
                )
        declared = declared_parameter_sizes(vec_env)
        if declared is not None and declared != tuple(self.layout.parameter_sizes):
            raise ValueError(
                f"fine_tune: the new env declares {LAYOUT_ATTRIBUTE}={declared}, the model was trained with "
                f"{tuple(self.layout.parameter_sizes)}"
            )
        if self.policy.share_features_extractor and any(True for _ in self.actor.features_extractor.parameters()):
            raise ValueError(
                "fine_tune: the actor and the Q-networks share a features extractor with trainable parameters, so the "
                "actor-only phase would change the frozen Q-networks (and reset_actor would re-initialise them); "
                "train the source model with policy_kwargs=dict(share_features_extractor=False)"
            )
        if vec_env.num_envs != self.n_envs:
            if keep_replay_buffer:
                raise ValueError(
                    f"fine_tune: keep_replay_buffer needs the model's number of envs ({self.n_envs}), the new env has "
                    f"{vec_env.num_envs}"
                )
            self.n_envs = vec_env.num_envs  # set_env insists on the old count; the fresh buffer is sized to the new
        if self.seed is not None:
            vec_env.seed(self.seed)  # as the constructor seeds its env: a seeded model fine-tunes reproducibly
        self.set_env(vec_env)

        if keep_replay_buffer:
            if isinstance(self.replay_buffer, HerReplayBuffer):
                self.replay_buffer.env = vec_env  # relabel with the new task's compute_reward
        else:
            self.replay_buffer = self._fresh_replay_buffer()
        if reset_actor:
            self.reinitialise_actor()
        self._build_schedules()
        # The boundary in the model's current count; learn() moves it if the count restarts at 0.
        self.critics_frozen = actor_steps > 0
        self._critics_unfreeze_at = self.num_timesteps + actor_steps if actor_steps > 0 else None
        self.learn(actor_steps + critic_steps, **learn_kwargs)
        # With critic_steps == 0 the switch never fires: the model trains normally from here on.
        self.critics_frozen = False
        self._critics_unfreeze_at = None
        return self
