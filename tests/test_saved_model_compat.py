"""Models saved by sb3-hybrid 0.1.0 (one Q-network module per critic) load into today's stacked ensemble."""

from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridReachEnv
from sb3_hybrid.common.utils import EpisodeLinearSchedule

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.mark.parametrize("cls", [TSMPDQN, MPDQN, PDQN])
def test_model_saved_by_0_1_0_loads_with_the_same_outputs_and_optimizer_state(cls):
    name = f"{cls.__name__.lower()}_v0_1_0"
    expected = np.load(FIXTURES / f"{name}.npz")
    model = cls.load(FIXTURES / f"{name}.zip", env=HybridReachEnv())
    actions, _ = model.predict(expected["obs"], deterministic=True)
    np.testing.assert_array_equal([k for k, _ in actions], expected["k"])
    np.testing.assert_allclose(np.stack([x for _, x in actions]), expected["x"], atol=1e-6)
    obs = th.as_tensor(expected["obs"])
    with th.no_grad():
        params = model.actor(obs)
        np.testing.assert_allclose(model.critic(obs, params).numpy(), expected["q"], atol=1e-5)
        np.testing.assert_allclose(model.critic_target(obs, params).numpy(), expected["q_target"], atol=1e-5)
    # Adam's moments, stacked per layer the way the ensemble stacks the weights, continue where they were
    state = model.critic.optimizer.state_dict()["state"]
    assert len(state) == len(list(model.critic.parameters()))
    n = model.critic.n_critics
    old = expected["critic_exp_avg"]
    new = [state[i]["exp_avg"].numpy() for i in sorted(state)]
    assert sum(a.size for a in new) == old.size
    # 0.1.0 ordered the moments network by network (w0, b0, w1, b1, ...): compare network 0's first weight
    first_layer = new[0][0].T  # network 0's state part of the first layer, as nn.Linear holds it (H, F)
    n_features = first_layer.shape[1]
    hidden = first_layer.shape[0]
    old_first = old[: hidden * (n_features + new[1].shape[1])].reshape(hidden, -1)
    np.testing.assert_allclose(old_first[:, :n_features], first_layer, atol=1e-7)
    model.learn(40)  # and training continues
    assert n == (2 if cls is TSMPDQN else 1)


@pytest.mark.parametrize("cls", [TSMPDQN, MPDQN, PDQN])
def test_model_saved_by_0_1_0_keeps_its_absolute_smoothing_schedule(cls):
    """0.1.x saved ``policy_noise_decay_episodes`` (its default 10,000) and no fraction: loaded, the absolute form
    is used, whatever the budget of the next learn()."""
    model = cls.load(FIXTURES / f"{cls.__name__.lower()}_v0_1_0.zip", env=HybridReachEnv())
    assert model.policy_noise_decay_episodes == 10_000
    model.learn(40, reset_num_timesteps=False)
    schedule = model.policy_noise_schedule
    assert isinstance(schedule, EpisodeLinearSchedule) and schedule.episodes == 10_000
    assert schedule.initial == model.policy_noise_initial and schedule.final == model.policy_noise_final


@pytest.mark.parametrize(("name", "episodes"), [("tsmpdqn_file_schedule_H20_seed0", 10_000),
                                                ("tsmpdqn_file_schedule_H10_seed0", 10_000),
                                                ("tsmpdqn_scaled_H20_seed0", 1_500)])
def test_committed_table_models_keep_their_smoothing_schedule(name, episodes):
    """The table's models saved before the fraction existed decay sigma over the episodes they were trained with."""
    path = Path(__file__).parent.parent / "results" / "models" / f"{name}.zip"
    model = TSMPDQN.load(path, device="cpu")
    assert model.policy_noise_decay_episodes == episodes
    schedule = model.policy_noise_schedule
    assert isinstance(schedule, EpisodeLinearSchedule) and schedule.episodes == episodes
    assert schedule(episodes // 2) == pytest.approx(0.1)
