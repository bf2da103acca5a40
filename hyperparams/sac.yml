# RL Zoo hyperparameters of SB3's SAC on the continuous velocity-control baseline (peg_envs.velocity.PegVelocityEnv:
# a 6-D twist held 0.3 s per step; see docs/peg_envs.md, "Baselines").
# The paper's values: two ReLU layers of 128 (actor and critics), batch size 128, replay memory 10,000,
# gamma 0.95. Elsewhere SB3's SAC defaults (learning rate 3e-4, tau 0.005, automatic entropy coefficient,
# one gradient step per step), with 1,000 random steps (3 episodes) before learning.
# max_primitives: 20 gives the episode the simulated time of H = 20 full-speed primitives: 334 steps of 0.3 s.
# n_timesteps counts velocity steps: 1M is about 3,000 episodes (the paper does not give its budget).

PegSquareVelocity-v0: &peg-velocity
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  learning_rate: !!float 3e-4
  buffer_size: 10000
  batch_size: 128
  gamma: 0.95
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  ent_coef: auto
  env_kwargs:
    max_primitives: 20
  # a string: RL Zoo evals it, and Monitor needs a tuple (a YAML list fails)
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The truncation after max_primitives ends the episode: the reward to go on success (docs/peg_envs.md) pays what
  # staying at the goal until then would earn, which is only right if nothing is earned after it. SB3's buffers
  # bootstrap through a truncation by default, and then hovering 3 mm short of the goal is worth about
  # 500 / (1 - 0.95) = 1e4, more than a success at H = 10 (TS-MP-DQN's H = 10 runs learned to stall: 0-11%
  # success; with this line 76% and 87%, benchmarks/baseline_pilots.py, tuning seeds 100-101).
  replay_buffer_kwargs:
    handle_timeout_termination: false

PegTriangleVelocity-v0:
  <<: *peg-velocity

PegPentagonVelocity-v0:
  <<: *peg-velocity

PegSquareTightVelocity-v0:
  <<: *peg-velocity

PegRoundVelocity-v0:
  <<: *peg-velocity
