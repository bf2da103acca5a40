import itertools

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_hybrid import MPDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv
from sb3_hybrid.common.utils import EpisodeLinearSchedule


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


class _NoiseLog(BaseCallback):
    """(episodes counted, sigma) at every env step, as the callback sees them: sigma was set by the previous step's
    ``_on_step``, from the episode count before that step's episode ended."""

    def __init__(self) -> None:
        super().__init__()
        self.log: list[tuple[int, float]] = []

    def _on_step(self) -> bool:
        self.log.append((self.model._episode_num, self.model.policy_noise))
        return True


def _sigma_followed(log: list[tuple[int, float]], episodes: float) -> None:
    for (episode, _), (_, noise) in itertools.pairwise(log):
        assert noise == pytest.approx(0.2 * max(0.0, 1 - episode / episodes), abs=1e-12)


def test_policy_noise_decays_over_the_budget_in_episodes_equivalent_by_default():
    # HybridReachEnv truncates after max_steps = 8: learn(400) decays sigma over 400 / 8 = 50 episodes
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=0, batch_size=16, seed=0,
                    policy_kwargs={"net_arch": [16]})
    assert model.policy_noise_decay_episodes is None and model.policy_noise_decay_fraction == 1.0
    log = _NoiseLog()
    model.learn(400, callback=log)
    assert isinstance(model.policy_noise_schedule, EpisodeLinearSchedule)
    assert model.policy_noise_schedule.episodes == pytest.approx(50)
    _sigma_followed(log.log, 50)
    # at the start and half way through the decay; at the end (at least 49 episodes of at most 8 steps) near 0
    noise_at = {e: n for (e, _), (_, n) in itertools.pairwise(log.log)}
    assert noise_at[0] == pytest.approx(0.2) and noise_at[25] == pytest.approx(0.1)
    assert model.policy_noise <= 0.2 * (1 - 49 / 50) + 1e-12
    # a second learn() call has its own budget: 800 steps, 100 episodes; the count restarts as SB3's does
    model.learn(800)
    assert model.policy_noise_schedule.episodes == pytest.approx(100)
    # with the count continued, the budget is the total (SB3's progress): 800 + 160 steps, 120 episodes
    model.learn(160, reset_num_timesteps=False)
    assert model.policy_noise_schedule.episodes == pytest.approx(120)
    half = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=0, policy_noise_decay_fraction=0.5, seed=0)
    half.learn(80)
    assert half.policy_noise_schedule.episodes == pytest.approx(5)


def test_policy_noise_decay_episodes_is_absolute_whatever_the_budget():
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=0, batch_size=16, seed=0,
                    policy_kwargs={"net_arch": [16]}, policy_noise_decay_episodes=20, policy_noise_decay_fraction=0.1)
    log = _NoiseLog()
    model.learn(400, callback=log)
    assert model.policy_noise_schedule.episodes == 20  # the fraction is not used
    _sigma_followed(log.log, 20)
    noise_at = {e: n for (e, _), (_, n) in itertools.pairwise(log.log)}
    assert noise_at[10] == pytest.approx(0.1) and model.policy_noise == 0.0


def test_policy_noise_fraction_counts_timesteps_for_an_env_without_an_episode_limit():
    # HybridBanditEnv has neither spec.max_episode_steps nor max_steps: sigma follows learn()'s progress
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=0, policy_noise_decay_fraction=0.5, seed=0)
    values = []
    model.learn(100, callback=lambda _locals, _globals: values.append(model.policy_noise) is None)
    # sigma at the callback of step n was set after step n - 1: 0.2 (1 - (n - 1) / 50), then 0 from step 51
    assert values[1] == pytest.approx(0.2 * (1 - 1 / 50))
    assert values[25] == pytest.approx(0.2 * (1 - 25 / 50))
    assert values[60] == 0.0 and model.policy_noise == 0.0
    with pytest.raises(ValueError, match="policy_noise_decay_fraction"):
        TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_noise_decay_fraction=-0.1)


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
