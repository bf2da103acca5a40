"""Env stepping overlapped with learning within one off-policy run (``TSMPDQN(overlap_env_steps=True)``).

Per env step, SB3's off-policy loop chooses the action, steps the env, stores the transition and then (every
``train_freq`` steps) runs the gradient steps: the env's physics and the learner's gradient step run one after
the other. Here the gradient steps that SB3 would run after env step t run while the env computes step t, in
one of two ways, picked from the env:

- **process**: the VecEnv at the bottom of the wrappers is a :class:`~stable_baselines3.common.vec_env.SubprocVecEnv`,
  whose ``step_async`` already hands the step to the env's own process; the learner runs in this one;
- **thread**: any other VecEnv (a ``DummyVecEnv``) is stepped by one background thread of this process. MuJoCo
  (``mj_step``) and torch (inside each op) release the GIL, so the physics and the learner's tensor work run at
  the same time; the env's and the learner's Python code still take turns.

What changes: the gradient steps after transition t sample a replay buffer holding transitions up to t-1, and
see the model as it was when action t was chosen (its learning-rate progress, smoothing sigma, and what the
callbacks did at step t-1), one env step of lag: in a :func:`sb3_hybrid.fine_tune` run, for one, the critics start
training one gradient step later. The number of gradient steps, their batch sizes and the number of transitions
stored (each once) are those of the plain loop, and the next action is chosen by the updated policy. In thread
mode, keep torch to one thread (``torch.set_num_threads(1)`` on two cores), or its threads and the env's compete.
"""

from __future__ import annotations

import copy
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import RolloutReturn, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecEnvWrapper, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

__all__ = ["EnvStepRunner", "OverlapMixin", "check_overlap_settings", "overlap_mode"]


def _base_vec_env(env: VecEnv) -> VecEnv:
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


def overlap_mode(env: VecEnv) -> str:
    """How :class:`EnvStepRunner` steps ``env`` concurrently with the learner: ``"process"`` when the VecEnv under
    its wrappers is a SubprocVecEnv, else ``"thread"``."""
    return "process" if isinstance(_base_vec_env(env), SubprocVecEnv) else "thread"


def check_overlap_settings(train_freq: TrainFreq | Any) -> None:
    """Raise ``ValueError`` for the settings the overlapped loop cannot run.

    :param train_freq: the algorithm's ``train_freq`` (converted or not)
    """
    unit: Any
    if isinstance(train_freq, TrainFreq):
        unit = train_freq.unit
    else:
        unit = train_freq[1] if isinstance(train_freq, tuple) else "step"
    if TrainFrequencyUnit(unit) != TrainFrequencyUnit.STEP:
        # The gradient steps must start with the rollout's last env step, which an episode's end makes unknowable.
        raise ValueError(
            f"overlap_env_steps=True needs train_freq in steps (an int or (n, 'step')), got {train_freq!r}: with "
            "episodes, the env step after which SB3 trains is only known once it has run"
        )


class EnvStepRunner:
    """Runs one step of a VecEnv at a time while the caller does something else: ``start(actions)``, then
    ``wait()`` for the step's ``(obs, rewards, dones, infos)``.

    :param env: the VecEnv; see :func:`overlap_mode` for how it is stepped
    """

    def __init__(self, env: VecEnv):
        self.env = env
        self.mode = overlap_mode(env)
        self._executor: ThreadPoolExecutor | None = None
        if self.mode == "thread":
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sb3-hybrid-env-step")
        self._pending: Future[VecEnvStepReturn] | None = None
        self._in_flight = False

    def start(self, actions: Any) -> None:
        """Start one env step with ``actions`` (as ``VecEnv.step`` takes them)."""
        assert not self._in_flight, "an env step is already in flight"
        self.env.step_async(actions)
        if self._executor is not None:
            self._pending = self._executor.submit(self.env.step_wait)
        self._in_flight = True

    def wait(self) -> VecEnvStepReturn:
        """Wait for the step started last and return its result; an error of the env is raised here."""
        assert self._in_flight, "no env step in flight"
        self._in_flight = False
        if self._pending is not None:
            pending, self._pending = self._pending, None
            return pending.result()
        return self.env.step_wait()

    def close(self) -> None:
        """Finish a step still in flight (its result is dropped) and stop the thread."""
        if self._in_flight:
            try:
                self.wait()
            except Exception:
                # Closing after an error: the first error is the one that matters.
                pass
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None


def _frozen_normalization(env: VecNormalize) -> VecNormalize:
    """A copy of ``env`` for normalising replay samples, with its running statistics as they are now: the background
    thread updates the original's in ``step_wait`` while the gradient step reads them."""
    frozen = object.__new__(type(env))
    # The statistics' update assigns new arrays (RunningMeanStd.update_from_moments), so copying the objects suffices.
    frozen.__dict__.update(env.__dict__)
    obs_rms = env.obs_rms
    frozen.obs_rms = {key: copy.copy(rms) for key, rms in obs_rms.items()} if isinstance(obs_rms, dict) else copy.copy(obs_rms)
    frozen.ret_rms = copy.copy(env.ret_rms)
    return frozen


def _train_during_step(algo: OffPolicyAlgorithm, runner: EnvStepRunner, actions: Any, gradient_steps: int) -> VecEnvStepReturn:
    """Start the env step, run ``gradient_steps`` gradient steps, then return the env step's result."""
    vec_normalize = algo._vec_normalize_env
    if runner.mode == "thread" and vec_normalize is not None:
        algo._vec_normalize_env = _frozen_normalization(vec_normalize)
    runner.start(actions)
    try:
        algo.train(gradient_steps=gradient_steps, batch_size=algo.batch_size)
    except BaseException:
        # The env must not be left with a step in flight (a SubprocVecEnv would answer it to the next call).
        runner.close()
        raise
    finally:
        algo._vec_normalize_env = vec_normalize
    # train() puts the policy in training mode; acting within the rollout stays in eval mode, as in SB3's loop.
    algo.policy.set_training_mode(False)
    return runner.wait()


class _OverlappedVecEnv(VecEnvWrapper):
    """The VecEnv that SB3's ``collect_rollouts`` steps in an overlapped rollout: the rollout's last ``step``, when
    ``learn`` would train after it, runs the gradient steps while the env computes it; every other step is the env's.
    The rest of SB3's loop runs unchanged.

    :param algo: the algorithm whose rollout this is
    :param runner: what steps the env concurrently
    """

    # Set by rollout(), which the algorithm calls before each rollout.
    train_freq: TrainFreq
    learning_starts: int
    replay_buffer: ReplayBuffer
    num_collected_steps: int
    trained: bool

    def __init__(self, algo: OffPolicyAlgorithm, runner: EnvStepRunner):
        super().__init__(runner.env)
        self.algo, self.runner = algo, runner

    def rollout(self, train_freq: TrainFreq, learning_starts: int, replay_buffer: ReplayBuffer) -> None:
        """Start counting the steps of a new rollout, and whether its gradient steps ran (``trained``)."""
        self.train_freq, self.learning_starts, self.replay_buffer = train_freq, learning_starts, replay_buffer
        self.num_collected_steps, self.trained = 0, False

    def step(self, actions: Any) -> VecEnvStepReturn:
        algo, num_envs = self.algo, self.venv.num_envs
        # The same decision as OffPolicyAlgorithm.learn's after the rollout, taken before its last step.
        last_step = self.num_collected_steps + 1 == self.train_freq.frequency
        gradient_steps = algo.gradient_steps if algo.gradient_steps >= 0 else (self.num_collected_steps + 1) * num_envs
        trains = last_step and algo.num_timesteps + num_envs > self.learning_starts and gradient_steps > 0
        self.num_collected_steps += 1
        if trains and self.replay_buffer.size() > 0:
            self.trained = True
            return _train_during_step(algo, self.runner, actions, gradient_steps)
        return self.venv.step(actions)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()


class OverlapMixin(OffPolicyAlgorithm):
    """The ``overlap_env_steps`` option of an off-policy algorithm: its ``collect_rollouts`` runs the gradient steps
    that ``learn`` would run after a rollout during the rollout's last env step instead.

    They run there when ``learn`` would run them (past ``learning_starts``, ``gradient_steps`` != 0), except when
    the replay buffer is still empty (the first gradient steps of a run with ``learning_starts=0``, or of one
    resumed without its buffer): then nothing is overlapped and ``learn`` runs them after the rollout as usual. A
    callback that stops training at the last env step stops it after those gradient steps have run (SB3's loop
    would skip them). The algorithm's ``train`` must return at once when :meth:`_train_ran_in_rollout` says so.
    """

    overlap_env_steps: bool

    def _init_overlap(self, overlap_env_steps: bool) -> None:
        self.overlap_env_steps = overlap_env_steps
        self._overlap_runner: EnvStepRunner | None = None
        self._overlap_env: _OverlappedVecEnv | None = None
        #: set by an overlapped rollout whose gradient steps already ran, so that learn()'s own train call is skipped
        self._overlap_trained = False

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        self._overlap_trained = False
        if not self.overlap_env_steps:
            return super().collect_rollouts(
                env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
            )
        check_overlap_settings(train_freq)
        overlapped = self._overlap_env
        if overlapped is None or self._overlap_runner is None or self._overlap_runner.env is not env:
            self._close_overlap()
            self._overlap_runner = EnvStepRunner(env)
            overlapped = self._overlap_env = _OverlappedVecEnv(self, self._overlap_runner)
        overlapped.rollout(train_freq, learning_starts, replay_buffer)
        rollout = super().collect_rollouts(
            overlapped, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
        )
        self._overlap_trained = overlapped.trained
        return rollout

    def _train_ran_in_rollout(self) -> bool:
        """Whether the gradient steps of the rollout just collected already ran (then ``train`` must skip them);
        consumes the answer."""
        trained, self._overlap_trained = self._overlap_trained, False
        return trained

    def _close_overlap(self) -> None:
        """Stop the overlap: no thread outlives a run, and a stopped run leaves no skip for a later ``train`` call."""
        self._overlap_trained = False
        runner, self._overlap_runner, self._overlap_env = getattr(self, "_overlap_runner", None), None, None
        if runner is not None:
            runner.close()
