"""Invalid-action masks in TSMPDQN, MPDQN and PDQN: a masked k is never executed (the envs raise if it is), never
the target's max over k, and what the buffer stores as the next state's mask is that state's mask."""

from __future__ import annotations

import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from stable_baselines3.her import HerReplayBuffer

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common.buffers import MaskedReplayBufferSamples
from sb3_hybrid.common.envs import HybridBanditEnv, HybridGoalReachEnv, HybridMaskedBanditEnv, MaskedActionError
from sb3_hybrid.common.masks import InvalidActionMaskError, get_action_masks, is_masking_supported

th.set_num_threads(1)

ALGORITHMS = [TSMPDQN, MPDQN, PDQN]
SMALL = {"learning_starts": 32, "batch_size": 32, "policy_kwargs": {"net_arch": [32, 32]}}


class MaskedChainEnv(gym.Env):
    """A walk on positions 0..5 where the mask depends on the position: "finish" (k = 1) is valid only on even
    positions, "jump" (k = 2) only below 3. A masked action raises. Time limit: 4 steps (a truncation); the step's
    info carries the new state's mask. The observation holds the position, so a test can recompute any state's mask."""

    action_parameter_sizes = (1, 0, 1)

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0.0, 5.0, (1,), dtype=np.float32)
        self.action_space = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)))
        self.position, self.steps = 0, 0

    @staticmethod
    def mask_of(position: float) -> np.ndarray:
        return np.array([True, round(position) % 2 == 0, position < 2.5])

    def action_masks(self) -> np.ndarray:
        return self.mask_of(self.position)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.position, self.steps = int(self.np_random.integers(6)), 0
        return np.array([self.position], dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        k = int(action[0])
        if not self.action_masks()[k]:
            raise MaskedActionError(f"masked action {k} executed at position {self.position}")
        self.steps += 1
        if k == 0:
            self.position = (self.position + 1) % 6
        elif k == 2:
            self.position = min(5, self.position + 3)
        terminated = k == 1
        truncated = not terminated and self.steps >= 4
        info = {"action_mask": self.action_masks()}
        return np.array([self.position], dtype=np.float32), float(terminated), terminated, truncated, info


@pytest.mark.parametrize("algo", ALGORITHMS, ids=lambda a: a.__name__)
def test_masked_actions_are_never_executed_in_learning_or_prediction(algo):
    env = make_vec_env(HybridMaskedBanditEnv, n_envs=2, seed=0)
    # Epsilon stays high: many random choices, each of which must skip the masked action.
    model = algo("MlpPolicy", env, exploration_fraction=1.0, exploration_final_eps=0.5, seed=0, **SMALL)
    model.learn(400)
    eval_env = HybridMaskedBanditEnv()
    for i in range(30):
        obs, _ = eval_env.reset(seed=i)
        action, _ = model.predict(obs, action_masks=eval_env.action_masks())  # epsilon-greedy, masked
        eval_env.step(action)
        action, _ = model.predict(obs, deterministic=True, action_masks=eval_env.action_masks())
        eval_env.step(action)


def test_masked_choice_is_the_best_valid_action_and_random_choices_stay_valid():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0, **SMALL)
    obs = np.zeros((64, 4), dtype=np.float32)
    greedy, _ = model.policy.predict_flat(obs)
    masks = np.ones((64, 3), dtype=bool)
    masks[np.arange(64), [k for k, _ in greedy]] = False  # forbid what the unmasked greedy would take
    masked, _ = model.policy.predict_flat(obs, action_masks=masks)
    assert all(masks[i, k] for i, (k, _) in enumerate(masked))
    model.exploration_rate = 1.0
    actions, _ = model.predict(obs, action_masks=masks)
    assert all(masks[i, a[0]] for i, a in enumerate(actions))
    for mask in masks[:20]:
        assert mask[model._random_action(mask)[0]]


def test_q_target_max_runs_over_the_valid_next_actions_only():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0, **SMALL)
    # The last layer's bias makes action 2 worth far more than any other in every target network.
    with th.no_grad():
        model.critic_target.qf.biases[-1][:, :, 2] += 100.0
    next_obs = th.rand(8, 4)
    rewards, dones = th.zeros(8, 1), th.zeros(8, 1)
    masks = th.ones(8, 3, dtype=th.bool)
    masks[:4, 2] = False
    target = model._q_target(rewards, dones, next_obs, 0.9, 0.0, masks)
    with th.no_grad():
        q = model.critic_target(next_obs, model.actor_target(next_obs).clamp(-1, 1))  # (n, B, K)
    expected_valid = q[:, :4, :2].amax(dim=2).amin(dim=0)
    assert th.allclose(target[:4, 0], 0.9 * expected_valid, atol=1e-5)
    assert th.allclose(target[4:, 0], 0.9 * q[:, 4:, :].amax(dim=2).amin(dim=0), atol=1e-5)
    assert (target[:4, 0] < 50).all() and (target[4:, 0] > 50).all()
    unmasked = model._q_target(rewards, dones, next_obs, 0.9, 0.0)
    assert th.equal(unmasked[4:], target[4:])


@pytest.mark.parametrize("n_steps", [1, 2])
def test_stored_next_masks_are_the_masks_of_the_next_states(n_steps):
    env = make_vec_env(MaskedChainEnv, n_envs=2, seed=0)
    model = TSMPDQN("MlpPolicy", env, n_steps=n_steps, exploration_fraction=1.0, seed=0, **SMALL)
    model.learn(300)
    assert model.replay_buffer is not None
    seen_truncation = False
    for _ in range(5):
        sample = model.replay_buffer.sample(64)
        assert isinstance(sample, MaskedReplayBufferSamples)
        expected = np.stack([MaskedChainEnv.mask_of(float(p)) for p in sample.next_observations[:, 0]])
        assert np.array_equal(sample.next_action_masks.numpy(), expected)
    buffer = model.replay_buffer
    timeouts = buffer.timeouts[: buffer.pos].astype(bool)
    seen_truncation = bool(timeouts.any())
    assert seen_truncation  # the case where the env has reset: the mask came from info["action_mask"]


def test_masks_are_read_through_wrappers_and_vec_normalize():
    env = VecNormalize(make_vec_env(HybridMaskedBanditEnv, n_envs=2, seed=0))
    assert is_masking_supported(env) and get_action_masks(env).shape == (2, 3)
    model = MPDQN("MlpPolicy", env, seed=0, **SMALL)
    model.learn(100)


def test_all_false_masks_are_an_error():
    class AllMasked(HybridBanditEnv):
        def action_masks(self) -> np.ndarray:
            return np.zeros(3, dtype=bool)

    model = TSMPDQN("MlpPolicy", AllMasked(), **SMALL)
    with pytest.raises(InvalidActionMaskError, match="all False"):
        model.learn(10)
    with pytest.raises(InvalidActionMaskError, match="all False"):
        model.predict(np.zeros(4, dtype=np.float32), action_masks=np.zeros(3, dtype=bool))


class MaskedGoalReachEnv(HybridGoalReachEnv):
    def action_masks(self) -> np.ndarray:
        return np.ones(2, dtype=bool)


@pytest.mark.parametrize(
    ("env_fn", "kwargs", "unsupported"),
    [
        (MaskedGoalReachEnv, {"replay_buffer_class": HerReplayBuffer}, "HerReplayBuffer"),
        (HybridMaskedBanditEnv, {"overlap_env_steps": True}, "overlap_env_steps=True"),
        (HybridMaskedBanditEnv, {"optimize_memory_usage": True, "replay_buffer_kwargs": {"handle_timeout_termination": False}},
         "optimize_memory_usage=True"),
    ],
)
def test_masks_with_an_unsupported_feature_are_an_error_naming_it(env_fn, kwargs, unsupported):
    """What the buffer could not store a mask for (a relabelled goal, a step taken while training runs, a next state
    kept only as the following state) is refused when learning starts, not trained on with wrong masks."""
    policy = "MultiInputPolicy" if env_fn is MaskedGoalReachEnv else "MlpPolicy"
    model = TSMPDQN(policy, make_vec_env(env_fn, n_envs=1, seed=0), seed=0, **{**SMALL, **kwargs})
    with pytest.raises(NotImplementedError, match=f"Action masks are not supported with {re.escape(unsupported)}"):
        model.learn(10)


def test_without_action_masks_the_buffer_samples_are_sb3s():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0, **SMALL)
    model.learn(64)
    assert isinstance(model.replay_buffer, ReplayBuffer)
    assert "next_action_masks" not in vars(model.replay_buffer)
    assert type(model.replay_buffer.sample(8)) is ReplayBufferSamples


@pytest.mark.parametrize("algo", [*ALGORITHMS, "hppo"])
def test_without_action_masks_no_mask_code_runs(algo, monkeypatch):
    """An env without ``action_masks()`` must train and predict on the code paths that existed before masking: every
    function that reads, checks or stores a mask raises here."""
    import sb3_hybrid.common.prediction
    import sb3_hybrid.hppo.hppo
    import sb3_hybrid.tsmpdqn.tsmpdqn
    from sb3_hybrid import HPPO

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("a mask function ran for an env without action_masks()")

    for module, names in ((sb3_hybrid.tsmpdqn.tsmpdqn, ("check_action_masks", "get_action_masks", "store_next_action_masks",
                                                         "enable_next_action_masks")),
                          (sb3_hybrid.hppo.hppo, ("check_action_masks", "get_action_masks")),
                          (sb3_hybrid.common.prediction, ("check_action_masks",))):
        for name in names:
            monkeypatch.setattr(module, name, refuse)
    env = HybridBanditEnv()
    if algo == "hppo":
        model = HPPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    else:
        model = algo("MlpPolicy", env, seed=0, **SMALL)
    model.learn(96)
    obs, _ = env.reset(seed=1)
    model.predict(obs, deterministic=True)
    model.predict(obs, deterministic=False)


def test_sb3_contrib_masked_evaluate_policy_with_the_off_policy_family():
    evaluation = pytest.importorskip("sb3_contrib.common.maskable.evaluation")
    model = PDQN("MlpPolicy", HybridMaskedBanditEnv(), seed=0, **SMALL)
    mean, _ = evaluation.evaluate_policy(model, DummyVecEnv([HybridMaskedBanditEnv] * 2), n_eval_episodes=20, warn=False)  # type: ignore[arg-type]
    assert 0.0 <= mean <= 1.0
