"""TSMPDQN(overlap_env_steps=True): env steps overlapped with the gradient steps (sb3_hybrid.common.overlap)."""

from __future__ import annotations

import threading
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from sb3_hybrid import TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv
from sb3_hybrid.common.overlap import overlap_mode

SMALL: dict[str, Any] = {"learning_starts": 16, "batch_size": 8, "buffer_size": 60, "policy_kwargs": {"net_arch": [16, 16]}}


class LaggedReference(TSMPDQN):
    """What the overlap means, without threads or processes: the gradient steps that SB3 runs after a rollout run
    right after its last action is chosen, before that env step and before its transition is stored."""

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> Any:
        sampled = super()._sample_action(learning_starts, action_noise, n_envs)
        assert isinstance(self.train_freq, tuple)
        frequency = self.train_freq.frequency
        steps = self.gradient_steps if self.gradient_steps >= 0 else frequency * n_envs
        last_of_rollout = (self.num_timesteps // n_envs + 1) % frequency == 0
        if last_of_rollout and self.num_timesteps + n_envs > self.learning_starts and steps > 0:
            assert self.replay_buffer is not None
            if self.replay_buffer.size() == 0:
                self._train_after_rollout = True  # nothing to sample yet: SB3's order for this one
            else:
                TSMPDQN.train(self, steps, self.batch_size)
                self.policy.set_training_mode(False)
        return sampled

    def train(self, gradient_steps: int, batch_size: int = 128) -> None:
        if self.__dict__.pop("_train_after_rollout", False):
            TSMPDQN.train(self, gradient_steps, batch_size)


def _env(env_cls: type[gym.Env] = HybridReachEnv, n_envs: int = 1, vec_cls: type[VecEnv] = DummyVecEnv) -> VecEnv:
    return make_vec_env(env_cls, n_envs=n_envs, seed=0, vec_env_cls=vec_cls)


def _run(cls: type[TSMPDQN], env: VecEnv, steps: int = 90, **kwargs: Any) -> TSMPDQN:
    model = cls("MlpPolicy", env, seed=0, **{**SMALL, **kwargs})
    model.learn(steps)
    return model


def _buffer(model: TSMPDQN) -> dict[str, np.ndarray]:
    buffer = model.replay_buffer
    assert buffer is not None
    size = buffer.size()
    names = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    return {name: np.array(getattr(buffer, name)[:size]) for name in names}


def _assert_same(a: TSMPDQN, b: TSMPDQN) -> None:
    assert (a.num_timesteps, a._n_updates, a._episode_num) == (b.num_timesteps, b._n_updates, b._episode_num)
    assert a.replay_buffer is not None and b.replay_buffer is not None
    assert (a.replay_buffer.pos, a.replay_buffer.full) == (b.replay_buffer.pos, b.replay_buffer.full)
    for name, rows in _buffer(a).items():
        np.testing.assert_array_equal(rows, _buffer(b)[name], err_msg=name)
    for (name, p), q in zip(a.policy.state_dict().items(), b.policy.state_dict().values(), strict=True):
        assert th.equal(p, q), name


def _same_parameters(a: TSMPDQN, b: TSMPDQN) -> bool:
    return all(th.equal(p, q) for p, q in zip(a.policy.state_dict().values(), b.policy.state_dict().values(), strict=True))


@pytest.mark.parametrize(
    ("env_cls", "n_envs", "settings"),
    [
        (HybridReachEnv, 1, {}),
        # Every step ends an episode.
        (HybridBanditEnv, 1, {}),
        (HybridReachEnv, 1, {"train_freq": 3, "gradient_steps": 2}),
        (HybridReachEnv, 2, {"train_freq": 2, "gradient_steps": -1}),
        # The first gradient step finds an empty buffer: it runs after its env step, as without overlap.
        (HybridReachEnv, 1, {"learning_starts": 0}),
    ],
)
def test_threaded_overlap_equals_the_lagged_reference_with_the_plain_counts(
    env_cls: type[gym.Env], n_envs: int, settings: dict[str, Any]
) -> None:
    overlapped = _run(TSMPDQN, _env(env_cls, n_envs), overlap_env_steps=True, **settings)
    again = _run(TSMPDQN, _env(env_cls, n_envs), overlap_env_steps=True, **settings)
    reference = _run(LaggedReference, _env(env_cls, n_envs), **settings)
    plain = _run(TSMPDQN, _env(env_cls, n_envs), **settings)
    _assert_same(overlapped, again)
    _assert_same(overlapped, reference)
    assert overlapped.replay_buffer is not None and plain.replay_buffer is not None
    # Every transition stored once (the buffer wrapped around: 90 steps, 60 rows), and the plain loop's updates.
    assert overlapped.replay_buffer.full and plain.replay_buffer.full
    assert (overlapped.num_timesteps, overlapped._n_updates, overlapped.replay_buffer.pos) == (
        plain.num_timesteps,
        plain._n_updates,
        plain.replay_buffer.pos,
    )
    # The lag is real: the reference (and so the overlap) is not the plain run.
    assert plain._n_updates > 0 and not _same_parameters(plain, reference)


def test_process_overlap_equals_the_lagged_reference() -> None:
    env = _env(vec_cls=SubprocVecEnv)
    assert overlap_mode(env) == "process"
    overlapped = _run(TSMPDQN, env, overlap_env_steps=True)
    env.close()
    _assert_same(overlapped, _run(LaggedReference, _env()))


def test_thread_overlap_with_vec_normalize_reads_the_statistics_of_the_step_before() -> None:
    def normalized() -> VecNormalize:
        return VecNormalize(_env(), norm_reward=True)

    assert overlap_mode(normalized()) == "thread"
    _assert_same(_run(TSMPDQN, normalized(), overlap_env_steps=True), _run(LaggedReference, normalized()))


class _ThreadRecordingEnv(HybridReachEnv):
    threads: set[int] = set()

    def step(self, action: Any) -> Any:
        self.threads.add(threading.get_ident())
        return super().step(action)


def test_thread_mode_steps_the_env_in_another_thread_and_stops_it_after_learn() -> None:
    _ThreadRecordingEnv.threads = set()
    model = _run(TSMPDQN, _env(_ThreadRecordingEnv), steps=40, overlap_env_steps=True)
    assert threading.get_ident() in _ThreadRecordingEnv.threads  # the warm-up and the first step: no overlap
    assert len(_ThreadRecordingEnv.threads) == 2
    assert model._overlap_runner is None
    assert not any(t.name.startswith("sb3-hybrid-env-step") for t in threading.enumerate())


class _StopAt(BaseCallback):
    def __init__(self, step: int):
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        return self.num_timesteps < self.step


def test_a_callback_that_stops_training_stops_after_the_overlapped_gradient_step() -> None:
    models = {}
    for overlap in (False, True):
        model = TSMPDQN("MlpPolicy", _env(), seed=0, overlap_env_steps=overlap, **SMALL)
        model.learn(90, callback=_StopAt(40))
        models[overlap] = model
    plain, overlapped = models[False], models[True]
    assert plain.num_timesteps == overlapped.num_timesteps == 40
    assert plain.replay_buffer is not None and overlapped.replay_buffer is not None
    assert plain.replay_buffer.pos == overlapped.replay_buffer.pos == 39  # step 40 is not stored, as in SB3
    # SB3 skips the gradient step of the stopping step; the overlap had already taken it.
    assert overlapped._n_updates == plain._n_updates + 1
    # Nothing is left to skip: a later train() and learn() train.
    overlapped.train(1, overlapped.batch_size)
    assert overlapped._n_updates == plain._n_updates + 2
    overlapped.learn(10, reset_num_timesteps=False)
    assert overlapped._n_updates == plain._n_updates + 2 + 10


class _SaveAt(BaseCallback):
    def __init__(self, step: int, path: str):
        super().__init__()
        self.step, self.path = step, path

    def _on_step(self) -> bool:
        if self.num_timesteps == self.step:
            self.model.save(self.path)
            self.model.save_replay_buffer(self.path + "_buffer")
        return True


def test_saved_mid_run_and_resumed_every_transition_is_stored_once(tmp_path: Any) -> None:
    results = {}
    for overlap in (False, True):
        path = str(tmp_path / f"model_{overlap}")
        TSMPDQN("MlpPolicy", _env(), seed=0, overlap_env_steps=overlap, **{**SMALL, "buffer_size": 200}).learn(
            50, callback=_SaveAt(30, path)
        )
        data = load_from_zip_file(path + ".zip")[0]
        assert data is not None and data["overlap_env_steps"] is overlap
        assert "_overlap_runner" not in data and "_overlap_trained" not in data
        model = TSMPDQN.load(path, env=_env())
        model.load_replay_buffer(path + "_buffer")
        assert model.overlap_env_steps is overlap
        assert model.replay_buffer is not None and model.replay_buffer.pos == 29  # step 30 was in flight, as in SB3
        model.learn(10, reset_num_timesteps=False)
        results[overlap] = model
    plain, overlapped = results[False], results[True]
    assert plain.replay_buffer is not None and overlapped.replay_buffer is not None
    assert overlapped.num_timesteps == plain.num_timesteps == 40
    assert overlapped.replay_buffer.pos == plain.replay_buffer.pos == 29 + 10
    assert overlapped._n_updates == plain._n_updates + 1  # the saved weights include step 30's gradient step
    rows = _buffer(overlapped)
    transitions = np.concatenate([rows["observations"][:, 0], rows["next_observations"][:, 0], rows["actions"][:, 0]], axis=1)
    assert len(np.unique(transitions, axis=0)) == len(transitions)


def test_loading_with_overlap_turns_it_on(tmp_path: Any) -> None:
    model = TSMPDQN("MlpPolicy", _env(), seed=0, **SMALL)
    model.save(tmp_path / "m")
    loaded = TSMPDQN.load(tmp_path / "m", env=_env(), overlap_env_steps=True)
    loaded.learn(30)
    assert loaded.overlap_env_steps and loaded._n_updates == 30 - SMALL["learning_starts"]


def test_episode_train_frequency_is_refused() -> None:
    with pytest.raises(ValueError, match="overlap_env_steps=True needs train_freq in steps"):
        TSMPDQN("MlpPolicy", _env(), overlap_env_steps=True, train_freq=(1, "episode"))
    model = TSMPDQN("MlpPolicy", _env(), **SMALL, train_freq=(1, "episode"))
    model.overlap_env_steps = True
    with pytest.raises(ValueError, match="overlap_env_steps=True needs train_freq in steps"):
        model.learn(10)


class _FailingEnv(HybridReachEnv):
    def step(self, action: Any) -> Any:
        if getattr(self, "_count", 0) >= 30:
            raise RuntimeError("env broke")
        self._count = getattr(self, "_count", 0) + 1
        return super().step(action)


def test_an_env_error_in_the_background_step_reaches_learn_and_the_thread_stops() -> None:
    model = TSMPDQN("MlpPolicy", _env(_FailingEnv), seed=0, overlap_env_steps=True, **SMALL)
    with pytest.raises(RuntimeError, match="env broke"):
        model.learn(60)
    assert model._overlap_runner is None
    assert not any(t.name.startswith("sb3-hybrid-env-step") for t in threading.enumerate())
