"""Transfer learning between tasks with the same spaces: the two strategies of the TS-MP-DQN paper.

Paper: Zhang et al., "Learning Insertion Primitives with Discrete-Continuous Hybrid Action Space for
Robotic Assembly Tasks" (ICRA 2022), section "Transfer to Different Peg Shapes": "First, directly transfer
both the Q-network and the actor without fine-tuning. Second, fix the Q-network to retrain the actor network
for short episodes and then fine-tune the Q-network."

The first strategy needs no code: ``TSMPDQN.load(path, env=new_env)`` and ``evaluate_policy``. The second is
:func:`fine_tune`. Choices the paper leaves open, made here (see also README.md, "Transfer learning"):

- **one run**: both phases are ONE ``learn(actor_steps + critic_steps)`` call, whose callback unfreezes the
  critics after ``actor_steps`` env steps. So ``num_timesteps``, the logger, the TensorBoard run, the
  progress bar and the user's callback continue across the phases, and the exploration schedules span the
  whole fine-tuning budget, exactly as RL Zoo's ``-i`` route (one ``learn(n_timesteps)``) runs it;
- **replay buffer**: fresh by default (the old task's transitions belong to another hole); ``keep_replay_buffer``
  keeps them;
- **schedules**: as a fresh ``learn()`` (``reset_num_timesteps=True``): epsilon restarts at
  ``exploration_initial_eps`` and decays over ``exploration_fraction`` of ``actor_steps + critic_steps``; the
  smoothing sigma restarts at ``policy_noise_initial`` (episode count 0); the first ``learning_starts`` steps
  are uniformly random (they fill the fresh buffer and count towards the actor-only phase). Both schedules
  are rebuilt from the model's ``exploration_*`` and ``policy_noise_*`` attributes, so setting them before the
  call changes them;
- **actor reset**: new weights for the actor and its target (the target starts equal to the actor) and a new
  optimiser; with ``reset_actor=False`` the actor, its target and its optimiser state are kept;
- **seeding**: a model with a ``seed`` seeds the new env with it, as the constructor does;
- **phase boundary**: the gradient steps after env steps 1..``actor_steps`` train the actor alone; those after
  later steps train both (with ``train_freq`` in episodes, the switch falls inside a rollout).
"""

from __future__ import annotations

import numbers
from typing import TYPE_CHECKING, Any, TypeVar

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hybrid.common.spaces import LAYOUT_ATTRIBUTE, declared_parameter_sizes
from sb3_hybrid.tsmpdqn.tsmpdqn import TSMPDQN

if TYPE_CHECKING:
    from stable_baselines3.common.buffers import ReplayBuffer

SelfTSMPDQN = TypeVar("SelfTSMPDQN", bound=TSMPDQN)

__all__ = ["CriticsUnfreezeCallback", "fine_tune"]


class CriticsUnfreezeCallback(BaseCallback):
    """Ends the actor-only phase of a fine-tuning run: unfreezes the critics once ``num_timesteps`` passes
    the model's ``_critics_unfreeze_at``; logs ``train/critics_frozen`` (1 in the actor-only phase).

    :func:`fine_tune` and ``TSMPDQN.learn`` add it themselves; there is no need to pass it.

    :param verbose: 1 prints the step at which the critics are unfrozen
    """

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, TSMPDQN)
        unfreeze_at = model._critics_unfreeze_at
        # Strictly after: the gradient steps that follow env step `unfreeze_at` still belong to the actor phase.
        if model.critics_frozen and unfreeze_at is not None and model.num_timesteps > unfreeze_at:
            model.critics_frozen = False
            model._critics_unfreeze_at = None
            if self.verbose >= 1:
                print(f"fine_tune: critics unfrozen at step {model.num_timesteps}")
        self.logger.record("train/critics_frozen", float(model.critics_frozen))
        return True


def with_critics_unfreeze(model: TSMPDQN, callback: MaybeCallback, reset_num_timesteps: bool) -> MaybeCallback:
    """``callback`` plus a :class:`CriticsUnfreezeCallback` when a fine-tuning run is in its actor-only phase.

    Called by ``TSMPDQN.learn``, so that a model saved in the actor-only phase and loaded again resumes it:
    with ``reset_num_timesteps=False`` the critics unfreeze at the same step as before; with ``True`` the count
    restarts at 0 and the actor-only steps that were left run first.

    :param model: the model about to learn
    :param callback: the user's callback(s), as ``learn`` takes them
    :param reset_num_timesteps: the ``learn`` argument of that name
    :return: the callback to hand to SB3's ``learn``
    """
    if not model.critics_frozen or model._critics_unfreeze_at is None:
        return callback
    if reset_num_timesteps:
        model._critics_unfreeze_at = max(0, model._critics_unfreeze_at - model.num_timesteps)
    callbacks: list[BaseCallback] = [CriticsUnfreezeCallback(verbose=model.verbose)]
    for item in callback if isinstance(callback, list) else [] if callback is None else [callback]:
        callbacks.append(item if isinstance(item, BaseCallback) else ConvertCallback(item))
    return CallbackList(callbacks)


def _step_count(value: Any, name: str) -> int:
    # Integral floats are accepted: RL Zoo's YAML files write counts as `!!float 5e3`.
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        count = int(value)
    elif isinstance(value, float) and value.is_integer():
        count = int(value)
    else:
        raise ValueError(f"{name} must be a whole number of env steps, got {value!r}")
    if count < 0:
        raise ValueError(f"{name} must be >= 0, got {count}")
    return count


def fine_tune_actor_steps(model: TSMPDQN, total_timesteps: int) -> int:
    """Check ``model.fine_tune_actor_steps`` for a ``learn(total_timesteps)`` call (RL Zoo's route).

    :param model: the model whose ``fine_tune_actor_steps`` is set
    :param total_timesteps: the budget of that ``learn`` call, both phases together
    :return: the actor-only phase length
    """
    actor_steps = _step_count(model.fine_tune_actor_steps, "fine_tune_actor_steps")
    if model._n_updates == 0:
        raise ValueError(
            f"fine_tune_actor_steps={actor_steps} fine-tunes a trained model, but this one has never been trained: "
            "load one (RL Zoo: `rl_zoo3 train ... -i path/to/model.zip -params fine_tune_actor_steps:N`)"
        )
    if total_timesteps < actor_steps:
        raise ValueError(
            f"fine_tune_actor_steps={actor_steps} is longer than the whole budget of {total_timesteps} steps "
            "(n_timesteps, or -n, counts both phases)"
        )
    return actor_steps


def _fresh_replay_buffer(model: TSMPDQN) -> ReplayBuffer:
    # The same construction as TSMPDQN._setup_model, whose class and kwargs (n-step, HER) are already resolved.
    assert model.replay_buffer_class is not None
    kwargs = model.replay_buffer_kwargs.copy()
    if issubclass(model.replay_buffer_class, HerReplayBuffer):
        kwargs["env"] = model.env
    return model.replay_buffer_class(
        model.buffer_size,
        model.observation_space,
        model.action_space,
        device=model.device,
        n_envs=model.n_envs,
        optimize_memory_usage=model.optimize_memory_usage,
        **kwargs,
    )


def reinitialise_actor(model: TSMPDQN) -> None:
    """New random weights for the actor, its target equal to them, and a new actor optimiser.

    The weights are loaded into the existing modules, so every alias (``model.actor``, ``model.policy.actor``)
    stays valid.

    :param model: the model whose actor to reset
    """
    policy = model.policy
    fresh = policy.make_actor().state_dict()
    model.actor.load_state_dict(fresh)
    model.actor_target.load_state_dict(fresh)
    model.actor.optimizer = policy.optimizer_class(  # type: ignore[call-arg]
        model.actor.parameters(), lr=model.actor_lr_schedule(1.0), **policy._build_optimizer_kwargs()
    )


def fine_tune(
    model: SelfTSMPDQN,
    env: GymEnv | str,
    actor_steps: int,
    critic_steps: int,
    reset_actor: bool = True,
    *,
    keep_replay_buffer: bool = False,
    callback: MaybeCallback = None,
    log_interval: int = 4,
    tb_log_name: str | None = None,
    reset_num_timesteps: bool = True,
    progress_bar: bool = False,
) -> SelfTSMPDQN:
    """Transfer a trained model to a new task: retrain the actor against frozen Q-networks, then fine-tune both.

    The second transfer strategy of Zhang et al. (ICRA 2022), section "Transfer to Different Peg Shapes".
    Phase 1, ``actor_steps`` env steps on ``env``: the Q-networks and their targets are frozen (no gradient
    step, no soft update: bit-identical), and the actor, re-initialised when ``reset_actor`` (the paper learns
    it from scratch), trains against the frozen Q_1 on the new transitions. Phase 2, ``critic_steps`` env
    steps: everything trains as in ``learn``. Both phases are one ``learn`` run; see :mod:`sb3_hybrid.transfer`
    for the replay buffer, the schedules and the phase boundary. Works for :class:`~sb3_hybrid.TSMPDQN`,
    :class:`~sb3_hybrid.MPDQN` and :class:`~sb3_hybrid.PDQN`.

    :param model: the trained model; changed in place
    :param env: the new task (a Gymnasium env, a VecEnv or a registered id) with the model's spaces and layout
    :param actor_steps: env steps of the actor-only phase
    :param critic_steps: env steps of the phase that trains the Q-networks and the actor
    :param reset_actor: re-initialise the actor, its target and its optimiser; ``False`` starts from the old actor
    :param keep_replay_buffer: keep the old task's transitions instead of starting with an empty buffer
    :param callback: callback(s) of the run, called at every step of both phases, as in ``learn``
    :param log_interval: episodes between logs, as in ``learn``
    :param tb_log_name: name of the TensorBoard run (default: the algorithm's name), one run for both phases
    :param reset_num_timesteps: count steps and episodes from 0 (default: a new run on a new task, schedules
        restarted); ``False`` continues the model's count and schedules
    :param progress_bar: show one progress bar over both phases
    :return: the model
    """
    if not isinstance(model, TSMPDQN):
        raise TypeError(f"fine_tune takes a TSMPDQN, MPDQN or PDQN model, got {type(model).__name__}")
    actor_steps = _step_count(actor_steps, "actor_steps")
    critic_steps = _step_count(critic_steps, "critic_steps")
    if actor_steps + critic_steps == 0:
        raise ValueError("fine_tune needs actor_steps + critic_steps > 0")
    if isinstance(env, str):
        env = gym.make(env)
    vec_env = BaseAlgorithm._wrap_env(env, model.verbose)
    for what, new, old in (
        ("observation", vec_env.observation_space, model.observation_space),
        ("action", vec_env.action_space, model.action_space),
    ):
        if new != old:
            raise ValueError(
                f"fine_tune: the new env's {what} space {new} differs from the model's {old}; transfer needs the "
                "same spaces (all simulated peg ids share theirs)"
            )
    declared = declared_parameter_sizes(vec_env)
    if declared is not None and declared != tuple(model.layout.parameter_sizes):
        raise ValueError(
            f"fine_tune: the new env declares {LAYOUT_ATTRIBUTE}={declared}, the model was trained with "
            f"{tuple(model.layout.parameter_sizes)}"
        )
    if model.policy.share_features_extractor and any(True for _ in model.actor.features_extractor.parameters()):
        raise ValueError(
            "fine_tune: the actor and the Q-networks share a features extractor with trainable parameters, so the "
            "actor-only phase would change the frozen Q-networks (and reset_actor would re-initialise them); "
            "train the source model with policy_kwargs=dict(share_features_extractor=False)"
        )
    if vec_env.num_envs != model.n_envs:
        if keep_replay_buffer:
            raise ValueError(
                f"fine_tune: keep_replay_buffer needs the model's number of envs ({model.n_envs}), the new env has "
                f"{vec_env.num_envs}"
            )
        model.n_envs = vec_env.num_envs  # set_env insists on the old count; the fresh buffer is sized to the new
    if model.seed is not None:
        vec_env.seed(model.seed)  # as the constructor seeds its env: a seeded model fine-tunes reproducibly
    model.set_env(vec_env)

    if keep_replay_buffer:
        if isinstance(model.replay_buffer, HerReplayBuffer):
            model.replay_buffer.env = vec_env  # relabel with the new task's compute_reward
    else:
        model.replay_buffer = _fresh_replay_buffer(model)
    if reset_actor:
        reinitialise_actor(model)
    model._build_schedules()
    # The boundary in the model's current count; learn() moves it if the count restarts at 0.
    model.critics_frozen = actor_steps > 0
    model._critics_unfreeze_at = model.num_timesteps + actor_steps if actor_steps > 0 else None
    model.learn(
        actor_steps + critic_steps,
        callback=callback,
        log_interval=log_interval,
        tb_log_name=tb_log_name,
        reset_num_timesteps=reset_num_timesteps,
        progress_bar=progress_bar,
    )
    # With critic_steps == 0 the switch never fires: the returned model trains normally from here on.
    model.critics_frozen = False
    model._critics_unfreeze_at = None
    return model
