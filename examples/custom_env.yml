# RL Zoo hyperparameters of TS-MP-DQN on the example env HybridPoint-v0 (examples/custom_env.py), used by
# examples/custom_env_zoo.py: rl_zoo3 train --algo tsmpdqn --env HybridPoint-v0 --gym-packages custom_env
#   --conf-file examples/custom_env.yml   (with examples/ on PYTHONPATH, so that custom_env imports)
HybridPoint-v0:
  n_timesteps: 5000
  policy: MlpPolicy
  learning_starts: 100
  gamma: 0.9
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[64, 64]))"
  # The parameter layout: move owns x[0:2], slide x[2:3], finish nothing. The env declares it too (its class
  # attribute action_parameter_sizes); this keyword is how to declare it for an env that does not.
  action_parameter_sizes: [2, 1, 0]
