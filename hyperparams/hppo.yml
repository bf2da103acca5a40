# RL Zoo hyperparameters of HPPO (hybrid PPO, Fan et al., IJCAI 2019) on the peg_envs ids and the toy envs of
# sb3_hybrid.common.envs (registered by sb3_hybrid.zoo as HybridBandit-v0, HybridFormBandit-v0, HybridReach-v0,
# HybridMultiDiscreteBandit-v0, HybridMaskedBandit-v0).
# Peg ids: SB3's PPO defaults (two Tanh layers of 64, the actors sharing their encoder as in the paper) with the
# horizon and discount of the TS-MP-DQN files (max_primitives 20, gamma 0.95) and the changes below, chosen by four
# pilots of at most 5 minutes (about 17 minutes of training in all) on tuning seeds 100 and 101; seeds 0-2, the
# benchmark's, were never used to tune (docs/modules/hppo.md, "Results").
# PegReal-v0 needs the robot's address: add --env-kwargs robot:"'host:port'" token:"'...'" (see
# docs/guide/real_robot.md); a command-line --env-kwargs replaces the env_kwargs below.

PegSquare-v0: &peg
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 4
  # Short rollouts (4 x 64 primitives, about 13 episodes) and lr 1e-3: an update every 256 primitives instead of
  # PPO's 4 x 2048, so that a budget of 10,000-50,000 primitives gets tens of policy updates, not a handful.
  n_steps: 64
  batch_size: 64
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  # Entropy bonus on the choice of primitive only: on the parameters it pushes the Gaussian wider, and the
  # insertion needs translations exact to a few millimetres.
  ent_coef: 0.01
  parameter_ent_coef: 0.0
  # std exp(-1) = 0.37 in the scaled [-1, 1] parameter space: the default std 1 sends a third of the samples past
  # the bounds, where they are clipped.
  policy_kwargs: "dict(log_std_init=-1.0)"
  # handle_timeout_termination false: the reward to go on success pays what staying at the goal until the time limit
  # would earn, so a time-out must not be bootstrapped (see the note in tsmpdqn.yml).
  handle_timeout_termination: false
  env_kwargs:
    max_primitives: 20
  # The reward 10 ** (3 - d) is below 1 beyond 3 cm of the goal (1e-4 at the reset) and about 2e4 on a success:
  # PPO's normalised advantages are then decided by the few episodes that come near the hole. As in sac.yml: the goal reward scaled to 1
  # per step and potential-based shaping of 1 per cm of progress towards the nominal goal (gamma 1: progress only).
  # Pilots, deterministic success on 20 episodes: scaling alone 0.00 after 10,240 primitives, scaling and the settings
  # above 0.00 after 7,680 (seed 100); with the shaping 0.25 after 10,240 (seed 100, 46% of its training episodes
  # successful) and 0.00 after 7,680 (seed 101, 16%). Success is unchanged by the wrappers; monitor.csv logs the
  # env's own reward.
  env_wrapper:
    - peg_envs.wrappers.ScaleReward:
        scale: 0.001
    - peg_envs.wrappers.PotentialShaping:
        scale: 1.0
        gamma: 1.0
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
