import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer, RolloutBuffer
from stable_baselines3.her import HerReplayBuffer

from sb3_hybrid import TSMPDQN
from sb3_hybrid.common.buffers import (
    HybridDictReplayBuffer,
    HybridHerReplayBuffer,
    HybridNStepReplayBuffer,
    HybridReplayBuffer,
    buffer_action_space,
    encode_buffer_actions,
    hybrid_buffer_class,
    split_buffer_actions,
)
from sb3_hybrid.common.envs import HybridBanditEnv, HybridGoalReachEnv, HybridReachEnv


def test_buffer_rows_are_k_then_scaled_parameters():
    space = spaces.Tuple((spaces.Discrete(3), spaces.Box(0.0, 10.0, (4,), dtype=np.float32)))
    box = buffer_action_space(space)
    assert box.shape == (5,)
    np.testing.assert_array_equal(box.low, [0, -1, -1, -1, -1])
    np.testing.assert_array_equal(box.high, [2, 1, 1, 1, 1])
    rows = encode_buffer_actions(np.array([2, 0]), np.array([[0.5, -0.5, 1.0, -1.0], [0.0, 0.1, 0.2, 0.3]]))
    k, x = split_buffer_actions(th.as_tensor(rows))
    assert k.dtype == th.long and k.tolist() == [2, 0]
    np.testing.assert_allclose(x.numpy(), [[0.5, -0.5, 1.0, -1.0], [0.0, 0.1, 0.2, 0.3]], rtol=1e-6)


def test_sb3_classes_map_to_hybrid_versions():
    assert hybrid_buffer_class(ReplayBuffer) is HybridReplayBuffer
    assert hybrid_buffer_class(DictReplayBuffer) is HybridDictReplayBuffer
    assert hybrid_buffer_class(HerReplayBuffer) is HybridHerReplayBuffer
    assert hybrid_buffer_class(HybridNStepReplayBuffer) is HybridNStepReplayBuffer
    with pytest.raises(ValueError, match="cannot store hybrid actions"):
        hybrid_buffer_class(RolloutBuffer)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "env_fn, kwargs, expected",
    [
        (HybridBanditEnv, {}, HybridReplayBuffer),
        (HybridReachEnv, {"n_steps": 3}, HybridNStepReplayBuffer),
        (lambda: HybridReachEnv(dict_observation=True), {"policy": "MultiInputPolicy"}, HybridDictReplayBuffer),
        (
            HybridGoalReachEnv,
            {
                "policy": "MultiInputPolicy",
                "replay_buffer_class": HerReplayBuffer,
                "replay_buffer_kwargs": {"n_sampled_goal": 2},
            },
            HybridHerReplayBuffer,
        ),
    ],
)
def test_each_sb3_buffer_kind_stores_hybrid_rows_during_training(env_fn, kwargs, expected):
    policy = kwargs.pop("policy", "MlpPolicy")
    model = TSMPDQN(policy, env_fn(), learning_starts=20, batch_size=16, seed=0, **kwargs)
    model.learn(60)
    buffer = model.replay_buffer
    assert type(buffer) is expected
    rows = buffer.actions[: buffer.pos, 0]
    k = rows[:, 0]
    assert np.all(k == np.round(k)) and k.min() >= 0 and k.max() <= model.layout.n_discrete - 1
    assert np.all(np.abs(rows[:, 1:]) <= 1.0)
    assert len(set(k.tolist())) > 1  # more than one discrete action was tried


def test_replay_buffer_save_load_is_exact(tmp_path):
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=30, batch_size=16, seed=1)
    model.learn(80)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = TSMPDQN("MlpPolicy", HybridReachEnv(), seed=2)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    a, b = model.replay_buffer, other.replay_buffer
    assert type(b) is HybridReplayBuffer and b.pos == a.pos and b.full == a.full
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
