import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_hybrid import PDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv
from sb3_hybrid.common.policies import MultiPassQNetwork
from sb3_hybrid.common.spaces import hybrid_action_layout

SPACE = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (9,), dtype=np.float32)))
LAYOUT = hybrid_action_layout(SPACE, (4, 4, 1))


def q_jacobian(net: MultiPassQNetwork, features: th.Tensor, x: th.Tensor) -> th.Tensor:
    """d Q_k / d x_j for one sample: shape (K, P)."""
    return th.autograd.functional.jacobian(lambda params: net(features, params.unsqueeze(0))[0], x)


def test_multi_pass_q_k_depends_on_x_k_alone():
    th.manual_seed(0)
    net = MultiPassQNetwork(features_dim=5, layout=LAYOUT, net_arch=[32, 32])
    jac = q_jacobian(net, th.randn(1, 5), th.randn(9))
    owned = th.as_tensor(LAYOUT.parameter_mask()).bool()
    assert th.all(jac[~owned] == 0.0)
    assert th.all(jac[owned].abs() > 0.0)  # and it does depend on its own parameters


def test_single_pass_p_dqn_lacks_the_property():
    th.manual_seed(0)
    net = MultiPassQNetwork(features_dim=5, layout=LAYOUT, net_arch=[32, 32], multi_pass=False)
    jac = q_jacobian(net, th.randn(1, 5), th.randn(9))
    owned = th.as_tensor(LAYOUT.parameter_mask()).bool()
    assert th.any(jac[~owned].abs() > 1e-6)


def test_batched_forward_equals_k_separate_forwards():
    th.manual_seed(1)
    net = MultiPassQNetwork(features_dim=5, layout=LAYOUT, net_arch=[32, 32])
    features, x = th.randn(7, 5), th.randn(7, 9)
    batched = net(features, x)
    mask = th.as_tensor(LAYOUT.parameter_mask())
    for k in range(3):
        separate = net.q_net(th.cat([features, x * mask[k]], dim=1))[:, k]
        th.testing.assert_close(batched[:, k], separate)


@pytest.mark.parametrize("multi_pass", [True, False])
def test_taken_action_q_equals_the_full_forward(multi_pass):
    th.manual_seed(2)
    net = MultiPassQNetwork(features_dim=5, layout=LAYOUT, net_arch=[32, 32], multi_pass=multi_pass)
    features, x, k = th.randn(7, 5), th.randn(7, 9), th.tensor([0, 1, 2, 2, 1, 0, 0])
    th.testing.assert_close(net.forward_taken(features, x, k), net(features, x).gather(1, k.unsqueeze(1)))


def test_multi_pass_without_hidden_layers():
    net = MultiPassQNetwork(features_dim=5, layout=LAYOUT, net_arch=[])
    jac = q_jacobian(net, th.randn(1, 5), th.randn(9))
    assert th.all(jac[~th.as_tensor(LAYOUT.parameter_mask()).bool()] == 0.0)


def test_predict_single_and_batch_structure():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0)
    env = HybridBanditEnv()
    obs, _ = env.reset(seed=0)
    k, x = model.predict(obs, deterministic=True)[0]
    assert isinstance(k, int) and 0 <= k < 3
    assert x.shape == (3,) and x.dtype == np.float32 and env.action_space.contains((k, x))
    batch = np.stack([env.reset(seed=s)[0] for s in range(4)])
    actions, _ = model.predict(batch, deterministic=True)
    assert isinstance(actions, list) and len(actions) == 4
    assert all(env.action_space.contains(a) for a in actions)


def test_deterministic_predict_is_noise_free_and_stochastic_is_not():
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), seed=0, exploration_initial_eps=0.0)
    obs = np.zeros(1, dtype=np.float32)
    first = model.predict(obs, deterministic=True)[0]
    for _ in range(5):
        again = model.predict(obs, deterministic=True)[0]
        assert again[0] == first[0]
        np.testing.assert_array_equal(again[1], first[1])
    assert model.policy.parameter_noise_std == pytest.approx(0.2)
    noisy = [model.predict(obs, deterministic=False)[0][1] for _ in range(20)]
    deviation = np.abs(np.stack(noisy) - first[1]).max()
    assert 0 < deviation <= np.exp(-2) + 1e-6  # noise present, clipped at c (Box [-1, 1] is already scaled)


def test_epsilon_one_picks_random_discrete_actions():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0, exploration_initial_eps=1.0)
    obs = HybridBanditEnv().reset(seed=0)[0]
    ks = {model.predict(obs)[0][0] for _ in range(60)}
    assert ks == {0, 1, 2}


def test_separate_actor_and_q_architectures():
    model = PDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs={"net_arch": {"pi": [16], "qf": [32, 8]}})
    actor_layers = [m.out_features for m in model.actor.mu if isinstance(m, th.nn.Linear)]
    q_layers = [m.out_features for m in model.critic.q_networks[0].q_net if isinstance(m, th.nn.Linear)]
    assert actor_layers == [16, 3] and q_layers == [32, 8, 3]
    assert len(model.critic.q_networks) == 1


def test_algorithm_arguments_must_not_be_duplicated_in_policy_kwargs():
    with pytest.raises(ValueError, match="n_critics"):
        TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs={"n_critics": 1})
