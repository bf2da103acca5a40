# TS-MP-DQN with domain randomisation: tsmpdqn.yml's square entry (copied as it stands; a test keeps the two equal)
# plus an env_wrapper, peg_envs.wrappers.DomainRandomization, that draws the twin's reality gap per training episode
# (docs/guide/sim_to_real.md, "Domain randomisation"; keys and units in peg_envs/domain_randomization.py).
# Each range runs from the simulator (no gap) to the "hard" preset of peg_envs/robots/reality_gap.py, so the twin's
# "default" gap lies inside the training distribution and "hard" on its edge; the F/T filter is always on (8-30 Hz:
# a cut-off near 0 would be a filter no sensor has). Use it with -conf:
#   python -m rl_zoo3.train --algo tsmpdqn --env PegSquare-v0 -conf hyperparams/tsmpdqn_dr.yml -n 30000 --seed 0

PegSquare-v0:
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
  env_wrapper:
    - peg_envs.wrappers.DomainRandomization:
        gap_ranges:
          tool_stiffness_scale: [0.5, 1.0]
          twist_lag: [0.0, 0.03]  # s
          friction_scale: [1.0, 2.0]
          contact_stiffness_scale: [1.0, 3.0]
          contact_damping_scale: [0.5, 1.0]
          force_noise: [0.0, 0.2]  # N
          torque_noise: [0.0, 0.006]  # N m
          force_bias: [0.0, 0.2]  # N
          force_drift: [0.0, 0.02]  # N/s
          filter_cutoff: [8.0, 30.0]  # Hz
          latency: [0, 2]  # control periods
          jitter: [0.0, 0.1]
          peg_mass_scale: [1.0, 2.0]
