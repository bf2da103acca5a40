"""Transfer learning (sb3_hybrid.fine_tune, direct transfer, the RL Zoo route's model side).

The paper's second strategy: Q-networks frozen while the actor retrains, then both train. The tests check the
freezing bit for bit, the actor reset, the replay buffer, the step count and logger across the phases, save and
load mid-way, the errors, and a learning test on a pair of related toy tasks.
"""

import os

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

import sb3_hybrid
from sb3_hybrid import MPDQN, PDQN, TSMPDQN, fine_tune
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv

FAST = {"learning_starts": 32, "batch_size": 16, "policy_kwargs": {"net_arch": [32, 32]}}


def snapshot(module: nn.Module) -> dict[str, th.Tensor]:
    return {name: value.detach().clone() for name, value in module.state_dict().items()}


def identical(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[name], b[name]) for name in a)


def all_changed(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    """Every weight and bias tensor differs (not merely one of them)."""
    return all(not th.equal(a[name], b[name]) for name in a if a[name].is_floating_point())


@pytest.fixture(scope="module", params=[TSMPDQN, MPDQN, PDQN], ids=lambda c: c.__name__)
def trained(request, tmp_path_factory):
    """A model trained briefly on HybridReachEnv (goal 0), saved; each test loads its own copy."""
    model = request.param("MlpPolicy", HybridReachEnv(), seed=0, **FAST)
    model.learn(200)
    path = tmp_path_factory.mktemp("source") / "source.zip"
    model.save(path)
    return request.param, path


def load(trained, env=None):
    algo, path = trained
    return algo.load(path, env=env if env is not None else HybridReachEnv(goal=0.5))


class AtStep(BaseCallback):
    """Calls ``fn(model)`` in ``on_step`` at the given ``num_timesteps`` (before that step's gradient step)."""

    def __init__(self, step, fn):
        super().__init__()
        self.step, self.fn = step, fn

    def _on_step(self) -> bool:
        if self.model.num_timesteps == self.step:
            self.fn(self.model)
        return True


class Record(BaseCallback):
    """Appends ``critics_frozen`` at every step (after the phase switch of that step)."""

    def __init__(self, into):
        super().__init__()
        self.into = into

    def _on_step(self) -> bool:
        self.into.append(self.model.critics_frozen)
        return True


def test_exported():
    assert sb3_hybrid.fine_tune is fine_tune
    assert "fine_tune" in sb3_hybrid.__all__


def test_actor_phase_keeps_every_critic_parameter_bit_identical(trained):
    model = load(trained)
    critic, critic_target = snapshot(model.critic), snapshot(model.critic_target)
    actor_after_reset = {}
    fine_tune(
        model,
        HybridReachEnv(goal=0.5),
        actor_steps=150,
        critic_steps=0,
        callback=AtStep(1, lambda m: actor_after_reset.update(snapshot(m.actor))),
    )
    assert identical(snapshot(model.critic), critic)
    assert identical(snapshot(model.critic_target), critic_target)
    # The actor trained: every layer moved away from its fresh initialisation.
    assert all_changed(actor_after_reset, snapshot(model.actor))
    assert model.critics_frozen is False  # handed back ready for plain training


def test_second_phase_trains_the_critics_and_the_actor(trained):
    model = load(trained)
    critic, critic_target = snapshot(model.critic), snapshot(model.critic_target)
    at_boundary = {}

    def record(m):
        at_boundary.update(critic=snapshot(m.critic), target=snapshot(m.critic_target), actor=snapshot(m.actor))
        at_boundary["frozen"] = m.critics_frozen

    # Step 101 is the first of phase 2; its on_step runs before its gradient step, after the unfreezing.
    fine_tune(model, HybridReachEnv(goal=0.5), actor_steps=100, critic_steps=100, callback=AtStep(101, record))
    assert at_boundary["frozen"] is False
    assert identical(at_boundary["critic"], critic) and identical(at_boundary["target"], critic_target)
    assert all_changed(critic, snapshot(model.critic))
    assert all_changed(critic_target, snapshot(model.critic_target))
    assert all_changed(at_boundary["actor"], snapshot(model.actor))


@pytest.mark.parametrize("reset_actor", [True, False])
def test_reset_actor_decides_the_actor_the_run_starts_from(trained, reset_actor):
    model = load(trained)
    old_actor = snapshot(model.actor)
    old_optimizer_state = len(model.actor.optimizer.state)
    at_start = {}

    def record(m):
        at_start.update(actor=snapshot(m.actor), target=snapshot(m.actor_target), optimizer_state=len(m.actor.optimizer.state))

    fine_tune(model, HybridReachEnv(goal=0.5), 40, 0, reset_actor=reset_actor, callback=AtStep(1, record))
    assert old_optimizer_state > 0
    if reset_actor:
        assert all_changed(old_actor, at_start["actor"])
        assert identical(at_start["actor"], at_start["target"])  # a fresh target starts at the fresh actor
        assert at_start["optimizer_state"] == 0  # a new optimiser, no Adam moments from the old task
        assert model.actor is model.policy.actor  # the aliases still point at the trained module
    else:
        assert identical(old_actor, at_start["actor"])
        assert at_start["optimizer_state"] == old_optimizer_state


def test_one_run_across_the_phases(trained, tmp_path):
    model = load(trained)
    model.tensorboard_log = str(tmp_path)

    class Watch(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps, self.starts, self.loggers, self.frozen = [], 0, set(), []

        def _on_training_start(self):
            self.starts += 1

        def _on_step(self):
            self.steps.append(self.model.num_timesteps)
            self.loggers.add(id(self.model.logger))
            self.frozen.append(self.model.critics_frozen)
            return True

    watch = Watch()
    fine_tune(model, HybridReachEnv(goal=0.5), 60, 40, callback=watch, tb_log_name="transfer")
    assert watch.starts == 1 and len(watch.loggers) == 1
    assert watch.steps == list(range(1, 101)) and model.num_timesteps == 100
    assert watch.frozen == [True] * 60 + [False] * 40
    assert [p.name for p in tmp_path.iterdir()] == ["transfer_1"]  # one TensorBoard run for both phases


def test_replay_buffer_fresh_by_default_or_kept(trained):
    algo, path = trained
    model = algo.load(path, env=HybridReachEnv())
    model.learn(100)  # 100 transitions of the old task
    fine_tune(model, HybridReachEnv(goal=0.5), 30, 20)
    assert model.replay_buffer.size() == 50

    model = algo.load(path, env=HybridReachEnv())
    model.learn(100)
    fine_tune(model, HybridReachEnv(goal=0.5), 30, 20, keep_replay_buffer=True)
    assert model.replay_buffer.size() == 150


def test_save_and_load_in_the_actor_phase_resumes_it(trained, tmp_path):
    model = load(trained)
    checkpoint = tmp_path / "mid.zip"
    fine_tune(model, HybridReachEnv(goal=0.5), 100, 50, callback=AtStep(60, lambda m: m.save(checkpoint)))

    resumed = type(model).load(checkpoint, env=HybridReachEnv(goal=0.5))
    assert resumed.critics_frozen is True and resumed.num_timesteps == 60
    critic = snapshot(resumed.critic)
    resumed.learn(40, reset_num_timesteps=False)  # up to step 100: still the actor-only phase
    assert resumed.critics_frozen is True and identical(snapshot(resumed.critic), critic)
    resumed.learn(30, reset_num_timesteps=False)
    assert resumed.critics_frozen is False and all_changed(critic, snapshot(resumed.critic))

    # With the count restarted, the 40 actor-only steps left run first.
    resumed = type(model).load(checkpoint, env=HybridReachEnv(goal=0.5))
    frozen = []
    resumed.learn(60, callback=Record(frozen))
    assert frozen == [True] * 40 + [False] * 20


def test_errors_name_what_is_wrong(trained):
    model = load(trained)
    with pytest.raises(ValueError, match="observation space"):
        fine_tune(model, HybridBanditEnv(), 10, 10)
    with pytest.raises(ValueError, match="actor_steps must be >= 0"):
        fine_tune(model, HybridReachEnv(), -1, 10)
    with pytest.raises(ValueError, match="critic_steps must be a whole number"):
        fine_tune(model, HybridReachEnv(), 10, 2.5)
    with pytest.raises(ValueError, match="actor_steps \\+ critic_steps > 0"):
        fine_tune(model, HybridReachEnv(), 0, 0)
    with pytest.raises(TypeError, match="TSMPDQN, MPDQN or PDQN"):
        fine_tune(DQN("MlpPolicy", "CartPole-v1"), "CartPole-v1", 10, 10)


class LinearExtractor(BaseFeaturesExtractor):
    def __init__(self, observation_space: spaces.Box):
        super().__init__(observation_space, features_dim=8)
        self.linear = nn.Linear(int(np.prod(observation_space.shape)), 8)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.relu(self.linear(observations))


def test_refuses_a_trainable_extractor_shared_with_the_frozen_critics():
    kwargs = {"features_extractor_class": LinearExtractor, "share_features_extractor": True, "net_arch": [16]}
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=8, batch_size=8, policy_kwargs=kwargs)
    with pytest.raises(ValueError, match="share a features extractor"):
        fine_tune(model, HybridReachEnv(goal=0.5), 10, 10)


def test_learn_runs_fine_tuning_when_fine_tune_actor_steps_is_set(trained):
    """RL Zoo's route: ``load(path, env, fine_tune_actor_steps=N)`` then ``learn(n_timesteps)``."""
    algo, path = trained
    model = algo.load(path, env=HybridReachEnv(goal=0.5), fine_tune_actor_steps=30)
    critic, actor = snapshot(model.critic), snapshot(model.actor)
    frozen = []
    model.learn(50, callback=Record(frozen))
    assert frozen == [True] * 30 + [False] * 20
    assert all_changed(actor, snapshot(model.actor))  # reset, then trained
    assert all_changed(critic, snapshot(model.critic))
    assert model.fine_tune_actor_steps == 0  # consumed: a later learn() is plain training

    # Without it, -i stays plain continued training: the critics train from the first gradient step.
    model = algo.load(path, env=HybridReachEnv(goal=0.5))
    frozen.clear()
    model.learn(20, callback=Record(frozen))
    assert frozen == [False] * 20

    with pytest.raises(ValueError, match="never been trained"):
        algo("MlpPolicy", HybridReachEnv(), fine_tune_actor_steps=10, **FAST).learn(20)
    with pytest.raises(ValueError, match="longer than the whole budget"):
        algo.load(path, env=HybridReachEnv(), fine_tune_actor_steps=100).learn(50)


PEG_IDS = ["PegSquare-v0", "PegTriangle-v0", "PegPentagon-v0", "PegSquareTight-v0", "PegRound-v0"]


def test_direct_transfer_to_every_peg_id(tmp_path):
    """The paper's first strategy: a model trained on one peg runs unchanged on the others (same spaces)."""
    import peg_envs  # noqa: F401  (registers the ids)

    model = TSMPDQN("MlpPolicy", gym.make("PegSquare-v0", max_primitives=3), learning_starts=4, batch_size=4, seed=0)
    model.learn(8)
    model.save(tmp_path / "square.zip")
    for env_id in PEG_IDS[1:]:
        transferred = TSMPDQN.load(tmp_path / "square.zip", env=gym.make(env_id, max_primitives=3))
        assert identical(snapshot(transferred.policy), snapshot(model.policy))
        mean_return, _ = evaluate_policy(transferred, transferred.get_env(), n_eval_episodes=1, deterministic=True)
        assert np.isfinite(mean_return)


# Learning test on a pair of related toy tasks: HybridReachEnv with tolerance 0.15 (source) and 0.05 (target),
# the toy counterpart of the paper's transfer to a tighter hole. Measured with these settings (env steps to a mean
# return of 0.9 over 30 deterministic episodes, checked every 100 steps), seeds 0-7: from scratch 1100, 800, 1000,
# 900, 700, 600, 900, 800; fine-tuned 600, 600, 500, 600, 500, not within 1200, 1000, 500. So faster on 6 of 8
# seeds, not all: a retuned algorithm may move seeds 0 and 1 across the line. A shifted, unobserved goal
# (HybridReachEnv(goal=0.5)) is NOT such a pair: the old Q-network's "finish at 0" has to be unlearnt, and
# fine-tuning was slower than scratch (1000+ against 400-500 steps, seeds 0-2).
LEARNING_SEEDS = [int(s) for s in os.environ.get("SB3_HYBRID_LEARNING_SEEDS", "0,1").split(",")]
LEARNING = {"learning_starts": 64, "batch_size": 32, "exploration_fraction": 0.3, "policy_kwargs": {"net_arch": [64, 64]}}
SOURCE, TARGET = {"tolerance": 0.15}, {"tolerance": 0.05}
TARGET_RETURN, EVAL_EVERY, BUDGET = 0.9, 100, 1200


class StepsToReturn(BaseCallback):
    """Stops training once the deterministic mean return on ``env_kwargs`` reaches ``TARGET_RETURN``."""

    def __init__(self, env_kwargs):
        super().__init__()
        self.eval_env = Monitor(HybridReachEnv(**env_kwargs))
        self.eval_env.reset(seed=12345)  # the same evaluation episodes in both runs
        self.reached_at: float = float("inf")

    def _on_step(self) -> bool:
        if self.model.num_timesteps % EVAL_EVERY:
            return True
        mean_return, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=30, deterministic=True)
        if mean_return >= TARGET_RETURN:
            self.reached_at = self.model.num_timesteps
            return False
        return True


@pytest.mark.parametrize("seed", LEARNING_SEEDS)
def test_fine_tuning_learns_the_tighter_task_faster_than_scratch(seed):
    source = TSMPDQN("MlpPolicy", HybridReachEnv(**SOURCE), seed=seed, **LEARNING)
    source.learn(1000)
    source_eval = Monitor(HybridReachEnv(**SOURCE))
    source_eval.reset(seed=12345)  # seeded: an unseeded env would draw other episodes in every run
    source_return, _ = evaluate_policy(source, source_eval, n_eval_episodes=30, deterministic=True)
    assert source_return >= TARGET_RETURN  # else the comparison says nothing

    scratch = StepsToReturn(TARGET)
    TSMPDQN("MlpPolicy", HybridReachEnv(**TARGET), seed=seed, **LEARNING).learn(BUDGET, callback=scratch)
    tuned = StepsToReturn(TARGET)
    fine_tune(source, HybridReachEnv(**TARGET), 200, BUDGET - 200, callback=tuned)
    assert tuned.reached_at < scratch.reached_at, (tuned.reached_at, scratch.reached_at)


def test_zoo_fine_tunes_a_model_of_another_peg_with_i_and_fine_tune_actor_steps(tmp_path):
    """``rl_zoo3 train --env PegTriangle-v0 -i <PegSquare model> -params fine_tune_actor_steps:N``; without it, plain -i."""
    from zoo_cli import TINY, run_zoo

    run_zoo("train", "--algo", "tsmpdqn", "--env", "PegSquare-v0", "-f", str(tmp_path / "square"), *TINY, cwd=tmp_path)
    agent = tmp_path / "square" / "tsmpdqn" / "PegSquare-v0_1" / "PegSquare-v0.zip"
    source = TSMPDQN.load(agent)

    args = ("train", "--algo", "tsmpdqn", "--env", "PegTriangle-v0", "-i", str(agent), *TINY[:-2])
    params = ("-params", "learning_starts:50", "fine_tune_actor_steps:60")
    tuned = run_zoo(*args, "-f", str(tmp_path / "tuned"), *params, cwd=tmp_path)
    assert "fine_tune: critics unfrozen at step 61" in tuned.stdout
    model = TSMPDQN.load(tmp_path / "tuned" / "tsmpdqn" / "PegTriangle-v0_1" / "PegTriangle-v0.zip")
    assert model.fine_tune_actor_steps == 0 and not model.critics_frozen and model.num_timesteps == 100
    assert all_changed(snapshot(source.critic), snapshot(model.critic))  # phase 2 trained the loaded critics

    plain = run_zoo(*args, "-f", str(tmp_path / "plain"), "-params", "learning_starts:50", cwd=tmp_path)
    assert "Loading pretrained agent" in plain.stdout and "critics unfrozen" not in plain.stdout
