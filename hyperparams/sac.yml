# RL Zoo hyperparameters of SB3's SAC on the continuous velocity-control baseline (peg_envs.velocity.PegVelocityEnv:
# a twist held 0.3 s per step, here (vx, vy, vz, wz): rotation_axes below; see docs/envs/baselines.md).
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
    # The twist (vx, vy, vz, wz): the degrees of freedom the discrete baseline moves and the only ones the task
    # leaves uncertain. Random roll and pitch rates tilt the upright peg into the 20 degree safety stop.
    rotation_axes: z
    # One success pays the discounted value of staying at the goal (1000 x at most 1 / (1 - 0.95) = 2e4) instead of
    # the goal reward once per step left (up to 3e5 on a 334-step episode, against a few per step elsewhere); the
    # exploratory runs that lacked this and the scaling below flew out of the workspace after their first success
    # (docs/envs/baselines.md).
    reward_to_go_discount: 0.95
  # The reward is about 1e-3 wherever random twists go (the peg starts 6 cm from the goal, a step moves at most
  # 1.5 mm): potential-based shaping pays 1 per cm of progress towards the nominal goal (gamma 1: progress only,
  # no bonus for being far), against the goal reward scaled to 1 per step. With these three lines SAC went from
  # 0% to 100% of its curve episodes by 42,500 steps (benchmarks/baseline_pilots.py, variant shaped_scaled_4d,
  # tuning seed 100). Success, the table's measure, is unchanged by the wrappers.
  env_wrapper:
    - peg_envs.wrappers.ScaleReward:
        scale: 0.001
    - peg_envs.wrappers.PotentialShaping:
        scale: 1.0
        gamma: 1.0
  # a string: RL Zoo evals it, and Monitor needs a tuple (a YAML list fails)
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The truncation after max_primitives ends the episode: the reward to go on success (docs/envs/peg_in_hole.md) pays what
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

PegRoundTightVelocity-v0:
  <<: *peg-velocity

PegWaterproofVelocity-v0:
  <<: *peg-velocity

PegEthernetVelocity-v0:
  <<: *peg-velocity
