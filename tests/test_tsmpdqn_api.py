import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv
from sb3_hybrid.common.spaces import HybridActionSpaceError

SMALL = {"learning_starts": 32, "batch_size": 16, "policy_kwargs": {"net_arch": [32, 32]}}


def test_package_exports_the_three_algorithms():
    import sb3_hybrid

    assert {"TSMPDQN", "MPDQN", "PDQN"} <= set(sb3_hybrid.__all__)
    assert issubclass(MPDQN, TSMPDQN) and issubclass(PDQN, MPDQN)


def test_defaults_follow_the_paper():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv())
    assert (model.batch_size, model.buffer_size, model.gamma) == (128, 10_000, 0.95)
    assert model.policy.net_arch == [128, 128] and model.critic.qf.n_networks == 2
    assert model.policy_noise_initial == 0.2 and model.policy_noise_final == 0.0
    # the decay follows the learn() budget (1.0: budget / H episodes); the paper's absolute form is opt-in
    assert model.policy_noise_decay_episodes is None and model.policy_noise_decay_fraction == 1.0
    assert model.noise_clip == pytest.approx(np.exp(-2))
    assert isinstance(model.actor.mu[-1], th.nn.Tanh)


def test_non_hybrid_action_space_is_refused():
    with pytest.raises(HybridActionSpaceError, match="Tuple"):
        TSMPDQN("MlpPolicy", "Pendulum-v1")


def test_unknown_policy_name_is_refused():
    with pytest.raises(ValueError, match="CnnPolicy"):
        TSMPDQN("CnnPolicy", HybridBanditEnv())


def test_layout_argument_conflicting_with_env_is_refused():
    with pytest.raises(HybridActionSpaceError, match="declares"):
        TSMPDQN("MlpPolicy", HybridBanditEnv(), action_parameter_sizes=(1, 1, 1))


def test_wrong_shape_action_is_refused_by_the_env():
    env = HybridBanditEnv()
    env.reset(seed=0)
    with pytest.raises(HybridActionSpaceError, match="shape"):
        env.step((0, np.zeros(2, dtype=np.float32)))


def test_undeclared_layout_is_taken_from_the_argument():
    class Undeclared(HybridBanditEnv):
        action_parameter_sizes = None  # type: ignore[assignment]

    model = TSMPDQN("MlpPolicy", Undeclared(), action_parameter_sizes=(1, 2, 0))
    assert model.layout.parameter_sizes == (1, 2, 0)
    assert model.policy.layout.parameter_mask()[2].sum() == 0


def _equal_params(a: TSMPDQN, b: TSMPDQN) -> bool:
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    return sa.keys() == sb.keys() and all(th.equal(sa[key], sb[key]) for key in sa)


@pytest.mark.parametrize("algo", [TSMPDQN, MPDQN, PDQN])
def test_save_load_gives_identical_predictions(tmp_path, algo):
    model = algo("MlpPolicy", HybridReachEnv(), seed=0, **SMALL)
    model.learn(100)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model")
    assert type(loaded) is algo and _equal_params(model, loaded)
    assert loaded.layout.parameter_sizes == (1, 0)
    obs = np.linspace(-1, 1, 11, dtype=np.float32).reshape(-1, 1)
    for (k1, x1), (k2, x2) in zip(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]):
        assert k1 == k2
        np.testing.assert_array_equal(x1, x2)


def test_save_load_continues_training_identically(tmp_path):
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), seed=0, **SMALL)
    model.learn(150)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = TSMPDQN.load(tmp_path / "model", env=HybridReachEnv())
    loaded.load_replay_buffer(tmp_path / "buffer")
    model.set_env(HybridReachEnv())
    for m in (model, loaded):
        m.set_random_seed(7)
        m.learn(120, reset_num_timesteps=False)
    assert model.num_timesteps == loaded.num_timesteps == 270
    assert model._n_updates == loaded._n_updates
    assert model.exploration_rate == loaded.exploration_rate and model.policy_noise == loaded.policy_noise
    assert _equal_params(model, loaded)
    # and the optimizers went on from the same state
    assert th.equal(
        model.critic.optimizer.state_dict()["state"][0]["exp_avg"], loaded.critic.optimizer.state_dict()["state"][0]["exp_avg"]
    )


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_trains_on_two_envs(vec_env_cls):
    env = make_vec_env(HybridReachEnv, n_envs=2, vec_env_cls=vec_env_cls, seed=0)
    try:
        model = TSMPDQN("MlpPolicy", env, seed=0, **SMALL)
        model.learn(120)
        assert model.num_timesteps == 120 and model.replay_buffer.n_envs == 2
        actions, _ = model.predict(env.reset())
        assert len(actions) == 2
    finally:
        env.close()


def test_dict_observations_with_multi_input_policy():
    model = TSMPDQN("MultiInputPolicy", HybridReachEnv(dict_observation=True), seed=0, **SMALL)
    model.learn(100)
    obs, _ = HybridReachEnv(dict_observation=True).reset(seed=0)
    k, x = model.predict(obs, deterministic=True)[0]
    assert k in (0, 1) and x.shape == (1,)


def test_vec_normalize_evaluate_and_callbacks(tmp_path):
    env = VecNormalize(make_vec_env(HybridReachEnv, n_envs=1, seed=0), norm_reward=False)
    eval_env = VecNormalize(make_vec_env(HybridReachEnv, n_envs=1, seed=1), training=False, norm_reward=False)
    callbacks = [
        EvalCallback(eval_env, eval_freq=50, n_eval_episodes=3, log_path=str(tmp_path / "eval"), verbose=0),
        CheckpointCallback(save_freq=60, save_path=str(tmp_path / "ckpt"), save_replay_buffer=True, save_vecnormalize=True),
    ]
    model = TSMPDQN("MlpPolicy", env, seed=0, tensorboard_log=str(tmp_path / "tb"), **SMALL)
    model.learn(130, callback=callbacks, progress_bar=True)
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir() if p.suffix == ".zip") == [
        "rl_model_120_steps.zip",
        "rl_model_60_steps.zip",
    ]
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=3)
    assert 0.0 <= mean <= 1.0
    tags = _tensorboard_tags(tmp_path / "tb")
    assert {
        "train/critic_loss",
        "train/actor_loss",
        "train/mean_q",
        "rollout/exploration_rate",
        "rollout/policy_noise",
    } <= tags


def _tensorboard_tags(log_dir) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (run,) = [p for p in log_dir.iterdir() if p.is_dir()]
    assert run.name.startswith("TSMPDQN")
    accumulator = EventAccumulator(str(run))
    accumulator.Reload()
    return set(accumulator.Tags()["scalars"])


def test_policy_delay_updates_the_actor_less_often():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_delay=3, seed=0, **SMALL)
    before = [p.clone() for p in model.actor.parameters()]
    model.learn(34)  # 2 gradient steps after learning_starts: no actor update yet
    assert all(th.equal(a, b) for a, b in zip(before, model.actor.parameters()))
    model.learn(2, reset_num_timesteps=False)  # third gradient step updates the actor
    assert not all(th.equal(a, b) for a, b in zip(before, model.actor.parameters()))


def test_warmup_samples_the_whole_hybrid_space():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), learning_starts=1000, seed=0)
    actions, rows = model._sample_action(1000, n_envs=5)
    assert len(actions) == 5 and rows.shape == (5, 4)
    assert all(HybridBanditEnv().action_space.contains(a) for a in actions)


def test_custom_box_bounds_are_scaled_for_the_buffer():
    class WideBounds(HybridReachEnv):
        def __init__(self):
            super().__init__()
            self.action_space = spaces.Tuple((spaces.Discrete(2), spaces.Box(-4.0, 4.0, (1,), dtype=np.float32)))

    model = TSMPDQN("MlpPolicy", WideBounds(), learning_starts=50, seed=0)
    model.learn(50)
    assert np.abs(model.replay_buffer.actions[:50, 0, 1]).max() <= 1.0
    assert np.abs(model.replay_buffer.actions[:50, 0, 1]).max() > 0.5


def test_layout_is_read_or_inferred_through_subproc_vec_env():
    class NoAttribute(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        action_space = spaces.Tuple((spaces.Discrete(2), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)))

    for env_cls, expected in ((NoAttribute, (2, 2)), (HybridBanditEnv, (1, 2, 0))):
        env = SubprocVecEnv([env_cls, env_cls])
        try:
            assert TSMPDQN("MlpPolicy", env).layout.parameter_sizes == expected
            assert env.get_attr("observation_space")  # the workers survived the look-up
        finally:
            env.close()


def test_shared_features_extractor_is_soft_updated_once_and_clipped_on_critic_gradients():
    model = TSMPDQN("MlpPolicy", HybridBanditEnv(), policy_kwargs={"share_features_extractor": True}, tau=0.5, seed=0)
    trained = {id(p) for group in model.critic.optimizer.param_groups for p in group["params"]}
    assert not any(id(p) in trained for p in model.actor.features_extractor.parameters())
    targets = [*model.critic_target.parameters(), *model.actor_target.parameters()]
    with th.no_grad():
        for p in [*model.critic.parameters(), *model.actor.parameters()]:
            p.fill_(1.0)
        for p in targets:
            p.fill_(0.0)
    model._update_targets()
    assert all(th.allclose(p, th.full_like(p, 0.5)) for p in targets)  # each target moved by tau once
