import numpy as np
import pytest
import torch as th

from sb3_hybrid import MPDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv


def set_constant_q(critic: th.nn.Module, index: int, values: list[float]) -> None:
    """Make Q-network ``index`` of a critic output ``values`` (one per discrete action) whatever its input."""
    with th.no_grad():
        for p in critic.qf.network_parameters(index):
            p.zero_()
        critic.qf.biases[-1][index, 0].copy_(th.tensor(values))


def test_clipped_double_q_target_matches_hand_computation():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), gamma=0.9, seed=0)
    # Target net 1 prefers action 1 (5), target net 2 prefers action 2 (6):
    # min over nets of max over k = min(5, 6) = 5, whereas max over k of min over nets would give 4.
    set_constant_q(model.critic_target, 0, [1.0, 5.0, 2.0])
    set_constant_q(model.critic_target, 1, [3.0, 4.0, 6.0])
    rewards = th.tensor([[1.0], [0.5], [2.0]])
    dones = th.tensor([[0.0], [1.0], [0.0]])
    next_obs = th.zeros(3, 4)
    target = model._q_target(rewards, dones, next_obs, 0.9, noise_std=0.2)
    expected = th.tensor([[1.0 + 0.9 * 5.0], [0.5], [2.0 + 0.9 * 5.0]])
    th.testing.assert_close(target, expected)


def test_single_q_target_of_mp_dqn_is_plain_max():
    model = MPDQN("MlpPolicy", HybridBanditEnv(), gamma=0.5, seed=0)
    assert model.critic_target.qf.n_networks == 1
    set_constant_q(model.critic_target, 0, [1.0, 5.0, 2.0])
    target = model._q_target(th.tensor([[0.0]]), th.tensor([[0.0]]), th.zeros(1, 4), 0.5, noise_std=0.0)
    assert target.item() == pytest.approx(2.5)


def test_target_uses_target_actor_parameters():
    """With Q depending on x, the target must use the target actor's (clipped) parameters x'(s')."""
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), gamma=1.0, seed=0)
    qf = model.critic_target.qf
    for index in range(qf.n_networks):
        with th.no_grad():
            for p in qf.network_parameters(index):
                p.zero_()
            # identity-like path: first hidden unit copies parameter 0 (input index 4 + 0), relu, output 0 reads it
            qf.parameter_weight[index, 0, 0] = 1.0
            qf.weights[0][index, 0, 0] = 1.0
            qf.weights[1][index, 0, 0] = 1.0
    next_obs = th.zeros(2, 4)
    x0 = model.actor_target(next_obs)[:, 0].clamp(min=0.0)
    target = model._q_target(th.zeros(2, 1), th.zeros(2, 1), next_obs, 1.0, noise_std=0.0)
    th.testing.assert_close(target[:, 0], x0)


def test_policy_noise_decays_linearly_over_episodes():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_noise_decay_episodes=100, learning_starts=0, seed=0)
    schedule = model.policy_noise_schedule
    assert schedule(0) == pytest.approx(0.2)
    assert schedule(50) == pytest.approx(0.1)
    assert schedule(100) == pytest.approx(0.0)
    assert schedule(1000) == pytest.approx(0.0)
    model.learn(50)  # 50 one-step episodes
    assert model.policy_noise == pytest.approx(0.2 * (1 - 49 / 100), abs=0.003)
    assert model.policy_noise == schedule(49)  # read at the last step, before its episode was counted
    assert TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_noise_decay_episodes=0).policy_noise_schedule(0) == 0.0


def test_inverting_gradients_bounds_the_linear_actor():
    model = TSMPDQN(
        "MlpPolicy", HybridBanditEnv(), parameter_bounding="inverting_gradients", learning_starts=64, batch_size=32, seed=3
    )
    assert not any(isinstance(m, th.nn.Tanh) for m in model.actor.mu)
    model.learn(600)
    obs = th.as_tensor(np.stack([HybridBanditEnv().reset(seed=s)[0] for s in range(64)]))
    raw = model.actor(obs)
    # without squashing, only the inverted gradients keep the raw output near [-1, 1]
    assert raw.abs().max().item() < 1.5
