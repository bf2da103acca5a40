# RL Zoo hyperparameters of SB3's DQN on the discrete-primitive baseline (peg_envs.wrappers.DiscretePrimitives,
# 52 primitives; see docs/envs/baselines.md).
# The paper's values: two ReLU layers of 128, batch size 128, replay memory 10,000, gamma 0.95. Where the paper
# is silent, the values match hyperparams/tsmpdqn.yml and TSMPDQN's defaults, so the two differ in the action
# interface only: Q-network learning rate 1e-3, 128 random primitives before learning, one gradient step per
# primitive, soft target updates with tau 0.01 every step, epsilon from 1 to 0.05 over the first 10 %.
# The paper's horizon H (10 or 20 primitives per episode) is the env's max_primitives; 20 here.
# n_timesteps counts primitives: 200k is about 10,000 episodes of 20, the budget of tsmpdqn.yml.

PegSquareDiscrete-v0: &peg-discrete
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  learning_rate: !!float 1e-3
  buffer_size: 10000
  batch_size: 128
  gamma: 0.95
  learning_starts: 128
  train_freq: 1
  gradient_steps: 1
  tau: 0.01
  target_update_interval: 1
  exploration_fraction: 0.1
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  env_kwargs:
    max_primitives: 20
  # logs info["is_success"] in monitor.csv, for rl_zoo3 plot_train -y success
  # a string: RL Zoo evals it, and Monitor needs a tuple (a YAML list fails)
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The truncation after max_primitives ends the episode: the reward to go on success (docs/envs/peg_in_hole.md) pays what
  # staying at the goal until then would earn, which is only right if nothing is earned after it. SB3's buffers
  # bootstrap through a truncation by default, and then hovering 3 mm short of the goal is worth about
  # 500 / (1 - 0.95) = 1e4, more than a success at H = 10 (TS-MP-DQN's H = 10 runs learned to stall: 0-11%
  # success; with this line 76% and 87%, benchmarks/baseline_pilots.py, tuning seeds 100-101).
  replay_buffer_kwargs:
    handle_timeout_termination: false

PegTriangleDiscrete-v0:
  <<: *peg-discrete

PegPentagonDiscrete-v0:
  <<: *peg-discrete

PegSquareTightDiscrete-v0:
  <<: *peg-discrete

PegRoundDiscrete-v0:
  <<: *peg-discrete

PegRoundTightDiscrete-v0:
  <<: *peg-discrete

PegWaterproofDiscrete-v0:
  <<: *peg-discrete

PegEthernetDiscrete-v0:
  <<: *peg-discrete
