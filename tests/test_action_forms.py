"""Hybrid action spaces in the three forms (flat, nested, per-action Boxes): learning, bounds, VecEnvs, save/load.

HybridFormBanditEnv is HybridBanditEnv (optimal return 1.0, a uniformly random policy about 0.19) with each
action's parameters in bounds of their own; see tests/test_tsmpdqn_learning.py for the thresholds' style.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridFormBanditEnv
from sb3_hybrid.common.spaces import HybridActionSpaceError

FORMS = ["flat", "nested", "per_action"]
PER_ACTION_FORMS = ["nested", "per_action"]
FAST = {"learning_starts": 64, "batch_size": 32, "policy_kwargs": {"net_arch": [64, 64]}}
SMALL = {"learning_starts": 32, "batch_size": 16, "policy_kwargs": {"net_arch": [32, 32]}}


def parts(action, form: str) -> tuple[np.ndarray, ...]:
    """The per-action parameter arrays of one action in a per-action form."""
    return tuple(action[1]) if form == "nested" else tuple(action[1:])


# (algorithm, timesteps, mean return to reach). Measured at 600 steps, seeds 0-2, nested / per_action:
# TS-MP-DQN 0.93-0.96 / 0.92-0.95, MP-DQN 0.90-0.92 / 0.92-0.94, P-DQN 0.82-0.92 / 0.86-0.93. The bar 0.8 lies
# above what choosing every k right with each Box's centre as parameters scores (0.67): the parameters must be
# learned, in their own bounds.
LEARNING = [(TSMPDQN, 600, 0.8), (MPDQN, 600, 0.8), (PDQN, 600, 0.8)]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("form", PER_ACTION_FORMS)
@pytest.mark.parametrize("algo, timesteps, threshold", LEARNING, ids=[a.__name__ for a, *_ in LEARNING])
def test_each_algorithm_learns_the_per_action_forms(algo, timesteps, threshold, form, seed):
    model = algo("MlpPolicy", HybridFormBanditEnv(form), seed=seed, exploration_fraction=0.5, **FAST)
    model.learn(timesteps)
    eval_env = Monitor(HybridFormBanditEnv(form))
    eval_env.reset(seed=10_000 + seed)  # seeded: an unseeded env would draw other episodes in every run
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=50, deterministic=True)
    assert mean_return >= threshold


@pytest.mark.parametrize("seed", [0, 1])
def test_a_tuple_observation_flattened_by_gymnasium_trains(seed):
    env = gym.wrappers.FlattenObservation(HybridFormBanditEnv("nested", tuple_observation=True))
    obs, _ = env.reset(seed=0)
    assert isinstance(env.observation_space, spaces.Box) and env.observation_space.shape == (4,)
    assert obs[1:].sum() == 1.0 and set(obs[1:].tolist()) == {0.0, 1.0}  # [t, one-hot(c)]
    model = TSMPDQN("MlpPolicy", env, seed=seed, exploration_fraction=0.5, **FAST)
    model.learn(600)
    eval_env = Monitor(gym.wrappers.FlattenObservation(HybridFormBanditEnv("nested", tuple_observation=True)))
    eval_env.reset(seed=10_000 + seed)
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=50, deterministic=True)
    assert mean_return >= 0.8


class RecordActions(gym.Wrapper):
    """Checks that every action the env receives lies in its action space, and keeps them."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.actions: list = []

    def step(self, action):
        assert self.env.action_space.contains(action), action
        self.actions.append(action)
        return self.env.step(action)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("algo", [TSMPDQN, MPDQN])
def test_every_parameter_stays_inside_its_own_box_while_training(algo, form):
    # MP-DQN draws all parameters uniformly on epsilon steps, TS-MP-DQN smooths the actor's: both must land
    # inside each Box, whose bounds differ (jump in [0, 2], run in [-1, 1] x [0, 20]).
    env = RecordActions(HybridFormBanditEnv(form))
    model = algo("MlpPolicy", env, seed=0, **SMALL)
    model.learn(150)
    assert len(env.actions) == 150
    if form == "flat":
        x = np.stack([a[1] for a in env.actions])
        jump, run = x[:, :1], x[:, 1:]
    else:
        jump = np.stack([parts(a, form)[0] for a in env.actions])
        run = np.stack([parts(a, form)[1] for a in env.actions])
        assert jump.dtype == np.float32 and run.dtype == np.float64
    # Beyond [-1, 1], where one shared scale would have put them: each Box's own bounds were used.
    assert jump.max() > 1.2 and run[:, 1].max() > 5.0


@pytest.mark.parametrize("form", FORMS)
def test_saturated_actor_gives_exactly_each_box_bound(form):
    model = TSMPDQN("MlpPolicy", HybridFormBanditEnv(form), seed=0, **SMALL)
    obs, _ = HybridFormBanditEnv(form).reset(seed=0)
    last = model.actor.mu[-2]  # the output layer, before tanh
    for bias, expected in ((100.0, [2.0, 1.0, 20.0]), (-100.0, [0.0, -1.0, 0.0])):
        with th.no_grad():
            last.weight.zero_()
            last.bias.fill_(bias)
        action, _ = model.predict(obs, deterministic=True)
        x = action[1] if form == "flat" else np.concatenate(parts(action, form))
        np.testing.assert_allclose(x, expected)
        assert model.action_space.contains(action)


@pytest.mark.parametrize("form", PER_ACTION_FORMS)
def test_predict_gives_the_env_form_for_one_observation_and_explores_over_k(form):
    env = HybridFormBanditEnv(form)
    model = TSMPDQN("MlpPolicy", env, seed=0, **SMALL)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert isinstance(action, tuple) and isinstance(action[0], int)
    if form == "nested":
        assert len(action) == 2 and isinstance(action[1], tuple) and len(action[1]) == 3
        assert action[1][2].shape == (0,)  # the parameterless action's empty array
    else:
        assert len(action) == 3  # k, jump's and run's parameters: stop's Box is left out
    assert [p.shape for p in parts(action, form)][:2] == [(1,), (2,)]
    model.exploration_rate = 1.0  # every k drawn at random: the k replaced, the env's form kept
    explored = [model.predict(obs)[0] for _ in range(60)]
    assert {a[0] for a in explored} == {0, 1, 2}
    assert all(env.action_space.contains(a) for a in explored)


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
@pytest.mark.parametrize("form", FORMS)
def test_predict_step_round_trip_and_evaluate_on_vec_envs(form, vec_env_cls):
    # fork: the actions still cross the pipes pickled, but a worker starts in milliseconds instead of the
    # seconds a forkserver takes to import torch again (measured 0.03 s against 6-7 s on 2 busy cores).
    vec_env_kwargs = {"start_method": "fork"} if vec_env_cls is SubprocVecEnv else None
    env = make_vec_env(
        HybridFormBanditEnv,
        n_envs=2,
        seed=0,
        vec_env_cls=vec_env_cls,
        env_kwargs={"action_form": form},
        vec_env_kwargs=vec_env_kwargs,
    )
    try:
        model = TSMPDQN("MlpPolicy", env, seed=0, **SMALL)
        model.learn(60)  # warm-up steps and policy steps, both sent through the VecEnv in the env's form
        assert model.replay_buffer.pos == 30 and model.action_form.form == form
        actions, _ = model.predict(env.reset(), deterministic=False)
        assert isinstance(actions, list) and len(actions) == 2
        assert all(env.action_space.contains(a) for a in actions)
        _, rewards, dones, _ = env.step(actions)
        assert rewards.shape == (2,) and dones.all()
        mean_return, _ = evaluate_policy(model, env, n_eval_episodes=4)
        assert 0.0 <= mean_return <= 1.0
    finally:
        env.close()


@pytest.mark.parametrize("form", FORMS)
def test_save_load_keeps_the_form_predictions_and_replay_buffer(tmp_path, form):
    model = MPDQN("MlpPolicy", HybridFormBanditEnv(form), seed=0, **SMALL)
    model.learn(80)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = MPDQN.load(tmp_path / "model")  # no env: the form comes from the saved action space
    assert loaded.action_form.form == form and loaded.layout.parameter_sizes == (1, 2, 0)
    np.testing.assert_array_equal(loaded.layout.high, [2, 1, 20])
    obs = np.stack([HybridFormBanditEnv(form).reset(seed=s)[0] for s in range(8)])
    expected, _ = model.predict(obs, deterministic=True)
    got, _ = loaded.predict(obs, deterministic=True)
    for a, b in zip(expected, got, strict=True):
        assert a[0] == b[0] and loaded.action_space.contains(b)
        a_parts = (a[1],) if form == "flat" else parts(a, form)
        b_parts = (b[1],) if form == "flat" else parts(b, form)
        for pa, pb in zip(a_parts, b_parts, strict=True):
            assert pa.dtype == pb.dtype
            np.testing.assert_array_equal(pa, pb)
    loaded.load_replay_buffer(tmp_path / "buffer")
    np.testing.assert_array_equal(loaded.replay_buffer.actions, model.replay_buffer.actions)
    loaded.set_env(HybridFormBanditEnv(form))
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.num_timesteps == 100


@pytest.mark.parametrize(
    "action_space, message",
    [
        (spaces.Tuple((spaces.Discrete(3), spaces.Tuple((spaces.Box(-1, 1, (1,)),) * 2))), "one Box per discrete action"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Box(-1, 1, (1,)), spaces.Box(-np.inf, 0, (1,)))), "finite bounds"),
        (spaces.Tuple((spaces.MultiDiscrete([2, 2]), spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)))), "MultiDiscrete"),
        (spaces.Tuple((spaces.Discrete(2), spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (2, 1)))), "one-dimensional"),
    ],
)
def test_algorithms_refuse_unsupported_forms_with_the_reason(action_space, message):
    class Env(HybridFormBanditEnv):
        action_parameter_sizes = None  # type: ignore[assignment]

        def __init__(self):
            super().__init__()
            self.action_space = action_space

    with pytest.raises(HybridActionSpaceError, match=message):
        TSMPDQN("MlpPolicy", Env())
