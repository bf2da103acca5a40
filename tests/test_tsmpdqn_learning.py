"""Learning tests: small budgets, thresholds that a broken algorithm misses.

Reference points (2,000 episodes each): a uniformly random policy scores 0.19 on HybridBanditEnv and
0.14 on HybridReachEnv (always "finish" scores about 0.15, never finishing 0). The optimal return of
both is 1.0. CI runs seeds 0 and 1; set SB3_HYBRID_LEARNING_SEEDS=0,1,2 for more.
"""

import os

import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common.envs import HybridBanditEnv, HybridReachEnv

SEEDS = [int(s) for s in os.environ.get("SB3_HYBRID_LEARNING_SEEDS", "0,1").split(",")]
FAST = {"learning_starts": 64, "batch_size": 32, "policy_kwargs": {"net_arch": [64, 64]}}

# (algorithm, env, timesteps, fraction of the optimal return to reach)
CASES = [
    (TSMPDQN, HybridBanditEnv, 600, 0.8),
    (MPDQN, HybridBanditEnv, 600, 0.8),
    (PDQN, HybridBanditEnv, 600, 0.8),
    (TSMPDQN, HybridReachEnv, 1000, 0.9),
    (MPDQN, HybridReachEnv, 1000, 0.9),
    # P-DQN's single pass lets the move parameter leak into Q(finish): it learns, but slower and less
    # reliably here (measured 0.43 to 0.98 at 1500 steps over seeds 0-2), hence the lower bar.
    (PDQN, HybridReachEnv, 1500, 0.35),
]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(
    "algo, env_cls, timesteps, fraction", CASES, ids=[f"{a.__name__}-{e.__name__}" for a, e, *_ in CASES]
)
def test_reaches_a_fraction_of_the_optimal_return(algo, env_cls, timesteps, fraction, seed):
    exploration = 0.5 if env_cls is HybridBanditEnv else 0.3
    model = algo("MlpPolicy", env_cls(), seed=seed, exploration_fraction=exploration, **FAST)
    model.learn(timesteps)
    eval_env = Monitor(env_cls())
    eval_env.reset(seed=10_000 + seed)  # seeded: an unseeded env would draw other episodes in every run
    mean_return, _ = evaluate_policy(model, eval_env, n_eval_episodes=50, deterministic=True)
    assert mean_return >= fraction * env_cls.optimal_return
