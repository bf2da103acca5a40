import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor, create_mlp

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common import fastpath
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv
from sb3_hybrid.common.spaces import hybrid_action_layout
from sb3_hybrid.tsmpdqn.policies import MultiPassQEnsemble, ParameterActor

SPACE = spaces.Tuple((spaces.Discrete(3), spaces.Box(-1.0, 1.0, (9,), dtype=np.float32)))
LAYOUT = hybrid_action_layout(SPACE, (4, 4, 1))
OWNED = th.as_tensor(LAYOUT.parameter_mask()).bool()


def q_jacobian(net: MultiPassQEnsemble, features: th.Tensor, x: th.Tensor, index: int = 0) -> th.Tensor:
    """d Q_k / d x_j of network ``index`` for one sample: shape (K, P)."""
    return th.autograd.functional.jacobian(lambda params: net(features, params.unsqueeze(0))[index, 0], x)


@pytest.mark.parametrize("n_networks", [1, 2])
def test_multi_pass_q_k_depends_on_x_k_alone(n_networks):
    th.manual_seed(0)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[32, 32], n_networks=n_networks)
    for index in range(n_networks):
        jac = q_jacobian(net, th.randn(1, 5), th.randn(9), index)
        assert th.all(jac[~OWNED] == 0.0)
        assert th.all(jac[OWNED].abs() > 0.0)  # and it does depend on its own parameters


def test_single_pass_p_dqn_lacks_the_property():
    th.manual_seed(0)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[32, 32], multi_pass=False)
    jac = q_jacobian(net, th.randn(1, 5), th.randn(9))
    assert th.any(jac[~OWNED].abs() > 1e-6)


@pytest.mark.parametrize("net_arch", [[32, 32], [16], []])
def test_batched_forward_equals_k_separate_plain_forwards_of_each_network(net_arch):
    th.manual_seed(1)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=net_arch, n_networks=2)
    features, x = th.randn(7, 5), th.randn(7, 9)
    batched = net(features, x)
    assert batched.shape == (2, 7, 3)
    mask = th.as_tensor(LAYOUT.parameter_mask())
    for i in range(2):
        # network i on its own, as the nn.Linear layers it was initialised from would compute it
        layers = net.network_linear_layers(i)
        for k in range(3):
            hidden = th.cat([features, x * mask[k]], dim=1)
            for j, (weight, bias) in enumerate(layers):
                hidden = th.nn.functional.linear(hidden, weight, bias)
                hidden = th.relu(hidden) if j + 1 < len(layers) else hidden
            th.testing.assert_close(batched[i, :, k], hidden[:, k])
    th.testing.assert_close(net(features, x, networks=1), batched[:1])


def test_networks_are_initialised_as_separate_create_mlp_networks():
    th.manual_seed(4)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[8], n_networks=2)
    th.manual_seed(4)
    reference = [th.nn.Sequential(*create_mlp(5 + 9, 3, [8])) for _ in range(2)]
    for i, ref in enumerate(reference):
        linears = [m for m in ref if isinstance(m, th.nn.Linear)]
        for (weight, bias), layer in zip(net.network_linear_layers(i), linears, strict=True):
            th.testing.assert_close(weight, layer.weight)
            th.testing.assert_close(bias, layer.bias)


@pytest.mark.parametrize("multi_pass", [True, False])
def test_taken_action_q_equals_the_full_forward(multi_pass):
    th.manual_seed(2)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[32, 32], multi_pass=multi_pass, n_networks=2)
    features, x, k = th.randn(7, 5), th.randn(7, 9), th.tensor([0, 1, 2, 2, 1, 0, 0])
    th.testing.assert_close(net.forward_taken(features, x, k), net(features, x).gather(2, k.view(1, -1, 1).expand(2, -1, 1)))


def test_multi_pass_without_hidden_layers():
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[])
    jac = q_jacobian(net, th.randn(1, 5), th.randn(9))
    assert th.all(jac[~OWNED] == 0.0)


def _double_ensemble(multi_pass: bool, net_arch: list[int], activation: type[th.nn.Module], n: int) -> MultiPassQEnsemble:
    th.manual_seed(5)
    return MultiPassQEnsemble(5, LAYOUT, net_arch, activation, multi_pass=multi_pass, n_networks=n).double()


@pytest.mark.parametrize("multi_pass", [True, False])
@pytest.mark.parametrize("net_arch", [[16, 8], [8], []])
@pytest.mark.parametrize("activation", [th.nn.ReLU, th.nn.Tanh])
def test_hand_written_regression_gradient_equals_autograd(multi_pass, net_arch, activation):
    net = _double_ensemble(multi_pass, net_arch, activation, n=2)
    assert net.manual_gradients
    features = th.randn(11, 5, dtype=th.float64, requires_grad=True)
    x, k, target = th.randn(11, 9, dtype=th.float64), th.randint(0, 3, (11,)), th.randn(11, 1, dtype=th.float64)
    loss = (net.forward_taken(features, x, k) - target).square().mean(dim=(1, 2)).sum()
    expected = th.autograd.grad(loss, [*net.parameters(), features])
    got_loss, got_mean_q, feature_grad = fastpath.ensemble_regression_backward(net, features, x, k, target)
    th.testing.assert_close(got_loss, loss.detach())
    th.testing.assert_close(got_mean_q, net.forward_taken(features, x, k)[0].mean().detach())
    for param, want in zip(net.parameters(), expected[:-1], strict=True):
        th.testing.assert_close(param.grad, want)
    th.testing.assert_close(feature_grad, expected[-1])
    fastpath.ensemble_regression_backward(net, features, x, k, target)  # a second call accumulates, as backward() does
    for param, want in zip(net.parameters(), expected[:-1], strict=True):
        th.testing.assert_close(param.grad, 2 * want)


@pytest.mark.parametrize("multi_pass", [True, False])
@pytest.mark.parametrize("net_arch", [[16, 8], []])
@pytest.mark.parametrize("activation", [th.nn.ReLU, th.nn.Tanh])
def test_hand_written_actor_gradient_equals_autograd(multi_pass, net_arch, activation):
    net = _double_ensemble(multi_pass, net_arch, activation, n=2)
    features, x = th.randn(11, 5, dtype=th.float64), th.randn(11, 9, dtype=th.float64, requires_grad=True)
    value = net(features, x, networks=1)[0].sum(dim=1).mean()
    (expected,) = th.autograd.grad(value, x)
    got_value, got = fastpath.ensemble_q1_parameter_gradient(net, features, x)
    th.testing.assert_close(got_value, value.detach())
    th.testing.assert_close(got, expected)
    if multi_pass:
        assert th.all(got.view(11, 9) * 0 == 0)  # finite
    assert all(p.grad is None for p in net.parameters())  # the actor's gradient leaves the Q weights untouched


def test_activation_without_hand_written_backward_falls_back_to_autograd():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=32, batch_size=16, seed=0,
                    policy_kwargs={"activation_fn": th.nn.ELU, "net_arch": [8]})
    assert not model.critic.qf.manual_gradients
    before = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(64)
    assert all(not th.equal(a, b) for a, b in zip(before, model.critic.parameters(), strict=True))


def test_gradient_clipping_is_per_q_network():
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[8], n_networks=2)
    for p in net.parameters():
        p.grad = th.zeros_like(p)
        p.grad[0] = 100.0  # network 0: a huge gradient
        p.grad[1] = 1e-3  # network 1: a tiny one
    tiny = [p.grad[1].clone() for p in net.parameters()]
    net.clip_grad_norm_(1.0)
    norm0 = th.linalg.vector_norm(th.cat([p.grad[0].flatten() for p in net.parameters()]))
    assert norm0 == pytest.approx(1.0, rel=1e-4)
    # a joint clip over both networks would have scaled network 1 down too
    for p, before in zip(net.parameters(), tiny, strict=True):
        th.testing.assert_close(p.grad[1], before)


@pytest.mark.parametrize("n_networks", [1, 2])
def test_each_q_network_is_clipped_as_torch_clips_it_alone(n_networks):
    th.manual_seed(3)
    net = MultiPassQEnsemble(features_dim=5, layout=LAYOUT, net_arch=[8], n_networks=n_networks)
    for p in net.parameters():
        p.grad = th.randn_like(p) * 5.0
    expected = []
    for index in range(n_networks):
        alone = [th.nn.Parameter(p[index].detach().clone()) for p in net.parameters()]
        for copy, p in zip(alone, net.parameters(), strict=True):
            copy.grad = p.grad[index].clone()
        th.nn.utils.clip_grad_norm_(alone, 1.0)
        expected.append([copy.grad for copy in alone])
    net.clip_grad_norm_(1.0)
    for index in range(n_networks):
        for p, want in zip(net.parameters(), expected[index], strict=True):
            th.testing.assert_close(p.grad[index], want)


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
    assert model.policy_noise == pytest.approx(0.2)
    noisy = [model.predict(obs, deterministic=False)[0][1] for _ in range(20)]
    deviation = np.abs(np.stack(noisy) - first[1]).max()
    assert 0 < deviation <= np.exp(-2) + 1e-6  # noise present, clipped at c (Box [-1, 1] is already scaled)


def test_smoothing_sigma_and_clip_are_the_algorithms_and_reach_the_policy_as_arguments():
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), seed=0, exploration_initial_eps=0.0)
    obs = np.zeros(1, dtype=np.float32)
    greedy = model.predict(obs, deterministic=True)[0][1]
    # The policy alone holds no noise: it acts at the actor's parameters whatever `deterministic` says.
    for _ in range(5):
        np.testing.assert_array_equal(model.policy.predict(obs, deterministic=False)[0][1], greedy)
    # A clip set on the model takes effect at the next call, when acting as in training.
    model.noise_clip = 0.01
    noisy = np.stack([model.predict(obs)[0][1] for _ in range(20)])
    assert 0 < np.abs(noisy - greedy).max() <= 0.01 + 1e-6
    model.policy_noise = 0.0
    np.testing.assert_array_equal(model.predict(obs)[0][1], greedy)
    parameters = th.zeros(1000, 3)
    smoothed = model.policy.smooth(parameters, 0.5, 0.1)
    assert smoothed.abs().max().item() == pytest.approx(0.1)


@pytest.mark.parametrize("policy_kwargs", [None, {"net_arch": [16]}, {"net_arch": [16], "n_critics": 2}])
def test_the_algorithm_builds_the_layout_once_and_hands_it_down(tmp_path, policy_kwargs):
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs=policy_kwargs)
    assert model.policy.action_form is model.action_form
    for network in (model.actor, model.actor_target, model.critic, model.critic_target):
        assert network.layout is model.layout
    # The algorithm's own arguments reach the policy for its construction only: the saved policy_kwargs are the user's.
    assert model.policy_kwargs == ({} if policy_kwargs is None else policy_kwargs)
    model.save(tmp_path / "model.zip")
    loaded = TSMPDQN.load(tmp_path / "model.zip")
    assert loaded.policy_kwargs == model.policy_kwargs
    assert loaded.actor.layout is loaded.layout and loaded.layout.parameter_sizes == (1, 2, 0)


def test_epsilon_one_picks_random_discrete_actions():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0, exploration_initial_eps=1.0)
    obs = HybridBanditEnv().reset(seed=0)[0]
    ks = {model.predict(obs)[0][0] for _ in range(60)}
    assert ks == {0, 1, 2}


def test_separate_actor_and_q_architectures():
    model = PDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs={"net_arch": {"pi": [16], "qf": [32, 8]}})
    actor_layers = [m.out_features for m in model.actor.mu if isinstance(m, th.nn.Linear)]
    q_layers = [weight.shape[0] for weight, _ in model.critic.qf.network_linear_layers(0)]
    assert actor_layers == [16, 3] and q_layers == [32, 8, 3]
    assert model.critic.qf.n_networks == 1


def test_algorithm_arguments_must_not_be_duplicated_in_policy_kwargs():
    with pytest.raises(ValueError, match="n_critics"):
        TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs={"n_critics": 1})


def test_compiled_passes_train_like_the_plain_ones():
    """compile_updates=True runs the same maths through torch.compile (MP-DQN: no smoothing noise, whose random
    stream differs under compilation, so the two runs see identical numbers)."""

    def trained(compile_updates: bool) -> list[th.Tensor]:
        model = MPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=32, batch_size=16, seed=0,
                      compile_updates=compile_updates, policy_kwargs={"net_arch": [16]})
        model.learn(56)
        return [p.detach().clone() for p in model.policy.parameters()]

    untrained = MPDQN("MlpPolicy", HybridBanditEnv(), seed=0, policy_kwargs={"net_arch": [16]})
    initial = [p.detach().clone() for p in untrained.policy.parameters()]
    plain, compiled = trained(False), trained(True)
    assert any(not th.equal(a, b) for a, b in zip(initial, plain, strict=True))  # training moved the weights
    for a, b in zip(plain, compiled, strict=True):
        th.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def _actor(net_arch: list[int], activation: type[th.nn.Module], squash_output: bool) -> ParameterActor:
    th.manual_seed(6)
    box = spaces.Box(-1.0, 1.0, (5,), dtype=np.float32)
    return ParameterActor(box, SPACE, net_arch, FlattenExtractor(box), 5, LAYOUT, activation, squash_output=squash_output)


@pytest.mark.parametrize("net_arch", [[16, 8], []])
@pytest.mark.parametrize("activation", [th.nn.ReLU, th.nn.Tanh])
@pytest.mark.parametrize("squash_output", [True, False])
def test_hand_written_actor_backward_equals_autograd(net_arch, activation, squash_output):
    actor = _actor(net_arch, activation, squash_output)
    assert actor.manual_gradients
    obs, output_grad = th.randn(11, 5), th.randn(11, 9)
    output = actor(obs)
    expected = th.autograd.grad(output, list(actor.parameters()), output_grad)
    got, saved = fastpath.mlp_forward_saving(actor.mu, actor.extract_features(obs, actor.features_extractor))
    # the same addmm and mm calls as autograd's: the same numbers, not merely close ones
    assert th.equal(got, output.detach())
    with th.no_grad():
        assert th.equal(actor(obs), got)  # the no-grad forward takes the same path
    fastpath.mlp_backward_saved(actor.mu, saved, output_grad)
    for param, want in zip(actor.parameters(), expected, strict=True):
        assert th.equal(param.grad, want)
    fastpath.mlp_backward_saved(actor.mu, saved, output_grad)  # a second call accumulates, as backward() does
    for param, want in zip(actor.parameters(), expected, strict=True):
        th.testing.assert_close(param.grad, 2 * want)


def test_hand_written_actor_backward_leaves_a_frozen_weight_without_gradient():
    actor = _actor([16], th.nn.ReLU, True)
    first = actor.mu[0]
    first.weight.requires_grad_(False)
    _, saved = fastpath.mlp_forward_saving(actor.mu, th.randn(4, 5))
    fastpath.mlp_backward_saved(actor.mu, saved, th.ones(4, 9))
    assert first.weight.grad is None
    assert first.bias.grad is not None and actor.mu[2].weight.grad is not None


def test_actor_with_an_activation_without_hand_written_backward_trains_through_autograd():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=32, batch_size=16, seed=0,
                    policy_kwargs={"activation_fn": th.nn.ELU, "net_arch": [8]})
    assert not model.actor.manual_gradients
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(64)
    assert all(not th.equal(a, b) for a, b in zip(before, model.actor.parameters(), strict=True))


def test_training_with_the_hand_written_actor_backward_equals_autograd():
    """The same run, once with the written-out actor backward and once through autograd: the same weights."""

    def trained(manual: bool) -> list[th.Tensor]:
        model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=32, batch_size=16, seed=0,
                        policy_kwargs={"net_arch": [16]})
        for actor in (model.actor, model.actor_target):  # the target's no-grad forward too
            actor.allow_manual_gradients = manual
            assert actor.manual_gradients == manual
        model.learn(96)
        return [p.detach().clone() for p in model.policy.parameters()]

    untrained = TSMPDQN("MlpPolicy", HybridReachEnv(), seed=0, policy_kwargs={"net_arch": [16]})
    initial_actor = [p.detach().clone() for p in untrained.actor.parameters()]
    manual, autograd = trained(True), trained(False)
    # the actor's tensors come first in policy.parameters(): they moved
    assert all(not th.equal(a, b) for a, b in zip(initial_actor, manual, strict=False))
    for a, b in zip(manual, autograd, strict=True):
        assert th.equal(a, b)


def test_an_actor_changed_after_construction_goes_through_autograd():
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=32, batch_size=16, seed=0,
                    policy_kwargs={"net_arch": [16]})
    assert model.actor.manual_gradients
    model.learn(40)  # a filled buffer
    th.nn.utils.parametrizations.weight_norm(model.actor.mu[0])  # the layer's weight is now computed from two tensors
    assert not model.actor.manual_gradients
    observations = model.replay_buffer.sample(8).observations
    model._actor_backward(observations, list(model.actor.parameters()))
    weight = model.actor.mu[0].parametrizations.weight
    assert weight.original0.grad is not None and weight.original1.grad is not None  # what it trains gets gradients
    hooked = _actor([16], th.nn.ReLU, True)
    hooked.mu[2].register_forward_hook(lambda module, inputs, output: output * 2)
    assert not hooked.manual_gradients
    with th.no_grad():  # the no-grad forward runs the modules, hook included
        th.testing.assert_close(hooked(th.ones(2, 5)), hooked.mu(th.ones(2, 5)))


def test_the_old_module_path_of_the_policies_still_names_the_same_classes(tmp_path):
    """Saved models pickle the policy class by module path; models saved before the move name the old one."""
    import sb3_hybrid.common.policies as old
    import sb3_hybrid.tsmpdqn.policies as new

    for name in old.__all__:
        assert getattr(old, name) is getattr(new, name)
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), seed=0)
    model.save(tmp_path / "model.zip")
    assert TSMPDQN.load(tmp_path / "model.zip").policy_class is new.HybridPolicy
