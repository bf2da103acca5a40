# RL Zoo hyperparameters of HPPO (hybrid PPO, Fan et al., IJCAI 2019) on the peg_envs ids and the toy envs of
# sb3_hybrid.common.envs (registered by sb3_hybrid.zoo as HybridBandit-v0, HybridFormBandit-v0, HybridReach-v0,
# HybridMultiDiscreteBandit-v0, HybridMaskedBandit-v0).
# Peg ids: SB3's PPO defaults (two Tanh layers of 64, the actors sharing their encoder as in the paper) with the
# horizon and discount of the TS-MP-DQN files (max_primitives 20, gamma 0.95) and the same budget in primitives.
# handle_timeout_termination false: the reward to go on success pays what staying at the goal until the time limit would
# earn, so a time-out must not be bootstrapped (see the note in tsmpdqn.yml). Four envs: a rollout of 4 x 256
# primitives, about 50 episodes. These values are not tuned.
# PegReal-v0 needs the robot's address: add --env-kwargs robot:"'host:port'" token:"'...'" (see
# docs/guide/real_robot.md); a command-line --env-kwargs replaces the env_kwargs below.

PegSquare-v0: &peg
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 4
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.01
  handle_timeout_termination: false
  env_kwargs:
    max_primitives: 20
  # info["is_success"] in monitor.csv, for rl_zoo3 plot_train -y success (a string: Monitor needs a tuple)
  monitor_kwargs: "dict(info_keywords=('is_success',))"

PegTriangle-v0:
  <<: *peg

PegPentagon-v0:
  <<: *peg

PegSquareTight-v0:
  <<: *peg

PegRound-v0:
  <<: *peg

PegRoundTight-v0:
  <<: *peg

PegWaterproof-v0:
  <<: *peg

PegEthernet-v0:
  <<: *peg

PegReal-v0:
  <<: *peg
  n_envs: 1

# One-step bandits: tests/test_hppo.py's budget (a mean return above 0.8 of at most 1.0).
HybridBandit-v0: &bandit
  n_timesteps: 6000
  policy: MlpPolicy
  n_envs: 4
  n_steps: 64
  batch_size: 64
  learning_rate: !!float 1e-3
  ent_coef: 0.01

HybridFormBandit-v0:
  <<: *bandit

HybridMultiDiscreteBandit-v0:
  <<: *bandit

HybridMaskedBandit-v0:
  <<: *bandit

HybridReach-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  n_envs: 4
  n_steps: 128
  batch_size: 128
  gamma: 0.95
  learning_rate: !!float 1e-3
  ent_coef: 0.01
