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

PegTriangleVelocity-v0:
  <<: *peg-velocity

PegPentagonVelocity-v0:
  <<: *peg-velocity

PegSquareTightVelocity-v0:
  <<: *peg-velocity

PegRoundVelocity-v0:
  <<: *peg-velocity
