# RL Zoo hyperparameters of TS-MP-DQN on the peg_envs ids.
# Values from the paper (Zhang et al., ICRA 2022, section V): Q-network and actor of two ReLU layers of 128
# (the policy's default), batch size 128, replay memory 10,000, gamma 0.95, smoothing sigma 0.2 at the first episode
# decaying linearly to 0 over 10,000 trajectories, noise clip c = e^-2 (the default).
# The paper's horizon H (10 or 20 primitives per episode) is the env's max_primitives; 20 here.
# n_timesteps counts primitives. The paper does not give its training budget: 200k primitives are about
# 10,000 episodes of 20 primitives.
# PegReal-v0 needs the robot's address: add --env-kwargs robot:"'host:port'" token:"'...'" (see
# docs/guide/real_robot.md); a command-line --env-kwargs replaces the env_kwargs below.

PegSquare-v0: &peg
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  buffer_size: 10000
  batch_size: 128
  gamma: 0.95
  policy_noise_initial: 0.2
  policy_noise_final: 0.0
  # sigma decays over policy_noise_decay_fraction x n_timesteps / H episodes (episodes-equivalent of the budget,
  # H = max_primitives): 10,000 episodes at 200k primitives and H = 20, the paper's 10,000 trajectories, and 1,500
  # with -n 30000, so that sigma reaches 0 within any budget. An absolute policy_noise_decay_episodes replaces it:
  # with -params policy_noise_decay_episodes:10000 and -n 30000 sigma still is about 0.15 at the end, and
  # TS-MP-DQN stalls on zero-force insertions (docs/guide/benchmarks.md, the ablation tsmpdqn_file_schedule).
  policy_noise_decay_fraction: 1.0
  # Transfer (the paper's second strategy, sb3_hybrid.fine_tune): with -i <a model trained on another peg>.zip, the
  # first fine_tune_actor_steps primitives of n_timesteps retrain a fresh actor against the loaded Q-networks, frozen,
  # and the rest trains both, e.g. -i logs/tsmpdqn/PegSquare-v0_1/PegSquare-v0.zip -n 20000 -params
  # fine_tune_actor_steps:5000. 0: -i is plain continued training. Without -i a value > 0 is an error.
  fine_tune_actor_steps: 0
  env_kwargs:
    max_primitives: 20
  # info["is_success"] in monitor.csv, for rl_zoo3 plot_train -y success (a string: Monitor needs a tuple)
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The truncation after max_primitives ends the episode: the reward to go on success (docs/envs/peg_in_hole.md) pays what
  # staying at the goal until then would earn, which is only right if nothing is earned after it. SB3's buffers
  # bootstrap through a truncation by default, and then hovering 3 mm short of the goal is worth about
  # 500 / (1 - 0.95) = 1e4, more than a success at H = 10 (TS-MP-DQN's H = 10 runs learned to stall: 0-11%
  # success; with this line 76% and 87%, benchmarks/baseline_pilots.py, tuning seeds 100-101).
  replay_buffer_kwargs:
    handle_timeout_termination: false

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
