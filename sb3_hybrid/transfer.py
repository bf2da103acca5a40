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

from typing import TypeVar

import gymnasium as gym
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_hybrid.tsmpdqn import TSMPDQN
from sb3_hybrid.tsmpdqn.fine_tuning import CriticsUnfreezeCallback, step_count

SelfTSMPDQN = TypeVar("SelfTSMPDQN", bound=TSMPDQN)

__all__ = ["CriticsUnfreezeCallback", "fine_tune", "reinitialise_actor"]


def reinitialise_actor(model: TSMPDQN) -> None:
    """New random weights for the actor, its target equal to them, and a new actor optimiser (see
    :meth:`~sb3_hybrid.tsmpdqn.fine_tuning.FineTuningMixin.reinitialise_actor`).

    :param model: the model whose actor to reset
    """
    model.reinitialise_actor()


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
    actor_steps = step_count(actor_steps, "actor_steps")
    critic_steps = step_count(critic_steps, "critic_steps")
    if actor_steps + critic_steps == 0:
        raise ValueError("fine_tune needs actor_steps + critic_steps > 0")
    if isinstance(env, str):
        env = gym.make(env)
    return model._fine_tune(
        env,
        actor_steps,
        critic_steps,
        reset_actor,
        keep_replay_buffer,
        callback=callback,
        log_interval=log_interval,
        tb_log_name=tb_log_name,
        reset_num_timesteps=reset_num_timesteps,
        progress_bar=progress_bar,
    )
