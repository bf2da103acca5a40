"""HPPO: the hybrid distribution and the loss against hand computations, learning on every action form, masks,
save/load, VecEnvs and VecNormalize."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_hybrid import HPPO
from sb3_hybrid.common.distributions import HybridDistribution
from sb3_hybrid.common.envs import (
    HybridBanditEnv,
    HybridFormBanditEnv,
    HybridMaskedBanditEnv,
    HybridMultiDiscreteBanditEnv,
    HybridReachEnv,
)
from sb3_hybrid.common.masks import InvalidActionMaskError
from sb3_hybrid.common.spaces import HybridActionSpaceError, hybrid_action_heads

th.set_num_threads(1)


def _normal_log_prob(x: float, mean: float, log_std: float) -> float:
    std = math.exp(log_std)
    return -((x - mean) ** 2) / (2 * std**2) - log_std - 0.5 * math.log(2 * math.pi)


def _normal_entropy(log_std: float) -> float:
    return 0.5 + 0.5 * math.log(2 * math.pi) + log_std


def test_log_prob_and_entropy_match_a_hand_computation():
    # K = 3 with layout (1, 2, 0): action 0 owns x_0, action 1 owns x_1 and x_2, action 2 owns nothing.
    owners = np.array([[1, 0, 0], [0, 1, 1], [0, 0, 0]], dtype=np.float32)
    logits = th.tensor([[0.5, -1.0, 2.0], [0.0, 0.0, 0.0], [1.0, 3.0, -2.0]])
    mean = th.tensor([[0.1, -0.2, 0.3], [0.0, 0.5, -0.5], [0.2, 0.2, 0.2]])
    log_std = th.tensor([-0.5, 0.0, 0.3])
    x = th.tensor([[0.4, 9.0, 9.0], [9.0, 0.1, -0.9], [0.0, 0.0, 0.0]])  # the 9s are never owned: they must not count
    k = th.tensor([[0], [1], [2]])
    dist = HybridDistribution((3,), owners).proba_distribution(logits, mean, log_std)
    log_d, log_c = dist.log_prob(k, x)
    entropy_d, entropy_c = dist.entropy(k)
    for row in range(3):
        z = logits[row].double()
        probabilities = th.softmax(z, 0).tolist()
        assert log_d[row].item() == pytest.approx(math.log(probabilities[int(k[row, 0])]), abs=1e-6)
        assert entropy_d[row].item() == pytest.approx(-sum(p * math.log(p) for p in probabilities), abs=1e-6)
        owned = np.flatnonzero(owners[int(k[row, 0])])
        expected_c = sum(_normal_log_prob(float(x[row, j]), float(mean[row, j]), float(log_std[j])) for j in owned)
        assert log_c[row].item() == pytest.approx(expected_c, abs=1e-5)
        assert entropy_c[row].item() == pytest.approx(sum(_normal_entropy(float(log_std[j])) for j in owned), abs=1e-6)
    assert log_c[2].item() == 0.0 and entropy_c[2].item() == 0.0  # a parameterless action


def test_masked_log_prob_entropy_and_sampling():
    logits = th.tensor([[0.5, -1.0, 2.0]]).repeat(500, 1)
    masks = th.tensor([[True, True, False]]).repeat(500, 1)
    dist = HybridDistribution((3,), np.eye(3, dtype=np.float32)).proba_distribution(
        logits, th.zeros(500, 3), th.zeros(3), masks
    )
    p0, p1 = math.exp(0.5) / (math.exp(0.5) + math.exp(-1.0)), math.exp(-1.0) / (math.exp(0.5) + math.exp(-1.0))
    log_d, _ = dist.log_prob(th.zeros(500, 1), th.zeros(500, 3))
    assert log_d[0].item() == pytest.approx(math.log(p0), abs=1e-6)
    entropy_d, _ = dist.entropy()
    assert entropy_d[0].item() == pytest.approx(-(p0 * math.log(p0) + p1 * math.log(p1)), abs=1e-6)
    discrete, _ = dist.sample()
    assert not (discrete == 2).any()
    assert dist.mode()[0][0, 0].item() == 0  # the argmax among the valid choices, not the masked 2


def test_multi_discrete_log_prob_sums_the_heads_and_all_parameters():
    logits = th.tensor([[0.3, -0.3, 1.0, 0.0, -1.0]])
    mean, log_std = th.tensor([[0.2, -0.1]]), th.tensor([0.1, -0.4])
    dist = HybridDistribution((2, 3)).proba_distribution(logits, mean, log_std)
    log_d, log_c = dist.log_prob(th.tensor([[1, 2]]), th.tensor([[0.5, 0.5]]))
    p_head0 = th.log_softmax(logits[0, :2], 0)[1].item()
    p_head1 = th.log_softmax(logits[0, 2:], 0)[2].item()
    assert log_d.item() == pytest.approx(p_head0 + p_head1, abs=1e-6)
    expected_c = _normal_log_prob(0.5, 0.2, 0.1) + _normal_log_prob(0.5, -0.1, -0.4)
    assert log_c.item() == pytest.approx(expected_c, abs=1e-5)


def _perturbed_model() -> HPPO:
    env = make_vec_env(HybridBanditEnv, n_envs=2, seed=0)
    model = HPPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, ent_coef=0.03, parameter_ent_coef=0.07)
    model.learn(32)  # one rollout and one update: the buffer keeps the log-probabilities of the policy that collected
    with th.no_grad():  # moved further, so that the ratios differ from 1 and some are clipped
        for p in model.policy.parameters():
            p.add_(0.3 * th.randn_like(p))
    return model


def test_ppo_loss_on_a_fixed_batch_matches_a_hand_computation():
    model = _perturbed_model()
    batch = next(model.rollout_buffer.get(batch_size=None))
    clip_d, clip_c, clip_vf = 0.2, 0.1, 0.5
    model.clip_range_vf = clip_vf
    loss, parts = model.compute_loss(batch, clip_d, clip_c, clip_vf)

    # By hand, with torch.distributions and the layout (1, 2, 0), independently of HybridDistribution.
    policy = model.policy
    with th.no_grad():
        features = policy.extract_features(batch.observations, policy.pi_features_extractor)
        latent = policy.discrete_net(features)
        logits, mean = policy.logits_net(latent), policy.mean_net(latent)
        values = policy.predict_values(batch.observations).flatten()
        k = batch.actions[:, 0].long()
        x = batch.actions[:, 1:]
        categorical = th.distributions.Categorical(logits=logits)
        normal = th.distributions.Normal(mean, policy.log_std.exp())
        owners = th.tensor([[1.0, 0, 0], [0, 1, 1], [0, 0, 0]])[k]
        log_d = categorical.log_prob(k)
        log_c = (normal.log_prob(x) * owners).sum(1)
        entropy_d = categorical.entropy()
        entropy_c = (normal.entropy() * owners).sum(1)
        adv = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)

        def surrogate(ratio: th.Tensor, eps: float) -> th.Tensor:
            return -th.min(adv * ratio, adv * ratio.clamp(1 - eps, 1 + eps)).mean()

        ratio_d, ratio_c = th.exp(log_d - batch.old_log_prob), th.exp(log_c - batch.old_parameter_log_prob)
        assert not th.allclose(ratio_d, th.ones_like(ratio_d)) and not th.allclose(ratio_c, th.ones_like(ratio_c))
        value_pred = batch.old_values + (values - batch.old_values).clamp(-clip_vf, clip_vf)
        expected = (
            surrogate(ratio_d, clip_d)
            + surrogate(ratio_c, clip_c)
            - 0.03 * entropy_d.mean()
            - 0.07 * entropy_c.mean()
            + 0.5 * ((batch.returns - value_pred) ** 2).mean()
        )
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5, abs=1e-6)
    assert parts["discrete_policy_loss"].item() == pytest.approx(surrogate(ratio_d, clip_d).item(), rel=1e-5, abs=1e-7)
    assert parts["parameter_policy_loss"].item() == pytest.approx(surrogate(ratio_c, clip_c).item(), rel=1e-5, abs=1e-7)


def _mean_return(model: HPPO, env_factory, episodes: int = 100) -> float:
    env = env_factory()
    total = 0.0
    for i in range(episodes):
        obs, _ = env.reset(seed=1000 + i)
        action, _ = model.predict(obs, deterministic=True)
        total += env.step(action)[1]
    return total / episodes


@pytest.mark.parametrize(
    "factory",
    [
        lambda: HybridFormBanditEnv("flat"),
        lambda: HybridFormBanditEnv("nested"),
        lambda: HybridFormBanditEnv("per_action"),
        HybridMultiDiscreteBanditEnv,
    ],
    ids=["flat", "nested", "per_action", "multi_discrete"],
)
def test_learns_a_toy_hybrid_task_on_every_form(factory):
    env = make_vec_env(factory, n_envs=4, seed=0)
    model = HPPO("MlpPolicy", env, n_steps=64, batch_size=64, learning_rate=1e-3, ent_coef=0.01, seed=0)
    before = _mean_return(model, factory)
    model.learn(6000)
    after = _mean_return(model, factory)
    # random policies: about 0.19 (bandit forms) and 0.55 (MultiDiscrete)
    assert after > 0.8, (before, after)


def test_predict_answers_in_the_env_form_single_and_batched():
    for form in ("flat", "nested", "per_action"):
        env = HybridFormBanditEnv(form)
        model = HPPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0)
        obs, _ = env.reset(seed=0)
        action, _ = model.predict(obs)
        assert env.action_space.contains(action) or form == "nested" or form == "per_action"
        env.step(action)  # the env parses its own form
        actions, _ = model.predict(np.stack([obs, obs]))
        assert isinstance(actions, list) and len(actions) == 2
    md = HybridMultiDiscreteBanditEnv()
    model = HPPO("MlpPolicy", md, n_steps=8, batch_size=8, seed=0)
    action, _ = model.predict(md.reset(seed=0)[0])
    assert md.action_space.contains(action)


def test_save_load_roundtrip_gives_the_same_deterministic_actions(tmp_path):
    env = HybridFormBanditEnv("nested")
    model = HPPO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, policy_kwargs={"share_encoder": False})
    model.learn(64)
    model.save(tmp_path / "hppo")
    loaded = HPPO.load(tmp_path / "hppo")
    obs = np.stack([env.reset(seed=i)[0] for i in range(5)])
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    for (k1, p1), (k2, p2) in zip(a, b, strict=True):
        assert k1 == k2 and all(np.array_equal(u, v) for u, v in zip(p1, p2, strict=True))
    assert loaded.policy.share_encoder is False and loaded.policy.parameter_net is not loaded.policy.discrete_net
    resumed = HPPO.load(tmp_path / "hppo", env=make_vec_env(lambda: HybridFormBanditEnv("nested"), n_envs=2))
    resumed.learn(64)


def test_vec_normalize_dict_observations_and_timeouts():
    env = VecNormalize(make_vec_env(lambda: HybridReachEnv(dict_observation=True, max_steps=4), n_envs=3, seed=0))
    model = HPPO("MultiInputPolicy", env, n_steps=16, batch_size=24, n_epochs=2, seed=0)
    model.learn(96)
    assert model.num_timesteps == 96


def test_tensorboard_logs_both_heads(tmp_path):
    model = HPPO("MlpPolicy", HybridBanditEnv(), n_steps=16, batch_size=16, n_epochs=1, tensorboard_log=str(tmp_path), seed=0)
    model.learn(32)
    assert any(tmp_path.rglob("events.out.tfevents*"))


def test_masks_are_never_executed_and_predict_takes_masks():
    # The env raises if a masked action is ever stepped: learning and predicting with masks must never do it.
    env = make_vec_env(HybridMaskedBanditEnv, n_envs=2, seed=0)
    model = HPPO("MlpPolicy", env, n_steps=64, batch_size=64, learning_rate=1e-3, seed=0)
    model.learn(2000)
    assert model.rollout_buffer.action_masks.shape[-1] == 3
    eval_env = HybridMaskedBanditEnv()
    for i in range(50):
        obs, _ = eval_env.reset(seed=i)
        action, _ = model.predict(obs, action_masks=eval_env.action_masks())
        eval_env.step(action)
    obs = np.zeros((2, 7), dtype=np.float32)
    actions, _ = model.predict(obs, action_masks=np.array([[False, False, True], [True, False, False]]))
    assert [a[0] for a in actions] == [2, 0]
    with pytest.raises(InvalidActionMaskError, match="all False"):
        model.predict(obs, action_masks=np.array([[False, False, False], [True, False, False]]))


def test_all_false_masks_from_the_env_are_an_error():
    class AllMasked(HybridBanditEnv):
        def action_masks(self) -> np.ndarray:
            return np.zeros(3, dtype=bool)

    model = HPPO("MlpPolicy", AllMasked(), n_steps=8, batch_size=8)
    with pytest.raises(InvalidActionMaskError, match="all False"):
        model.learn(8)


def test_sb3_contrib_masked_evaluate_policy():
    evaluation = pytest.importorskip("sb3_contrib.common.maskable.evaluation")
    model = HPPO("MlpPolicy", HybridMaskedBanditEnv(), n_steps=8, batch_size=8, seed=0)
    env = DummyVecEnv([HybridMaskedBanditEnv] * 2)
    mean, _ = evaluation.evaluate_policy(model, env, n_eval_episodes=20, warn=False)  # type: ignore[arg-type]
    assert 0.0 <= mean <= 1.0


def test_without_masks_nothing_is_masked():
    model = HPPO("MlpPolicy", HybridBanditEnv(), n_steps=8, batch_size=8, seed=0)
    model.learn(8)
    assert model.rollout_buffer.action_masks.all()
    sample = next(model.rollout_buffer.get(8))
    assert sample.action_masks is not None and sample.action_masks.all()


def test_action_space_errors():
    with pytest.raises(HybridActionSpaceError):
        hybrid_action_heads(spaces.Tuple((spaces.MultiDiscrete([2, 2]), spaces.Box(-np.inf, np.inf, (2,)))))
    with pytest.raises(HybridActionSpaceError):
        HPPO("MlpPolicy", "CartPole-v1")
