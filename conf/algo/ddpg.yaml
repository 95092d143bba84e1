# DDPG (pipeline.algorithms.ddpg:DDPG + pipeline.runners.OffPolicyRunner). Paper, Table 1 and poster:
# Adam lr 3e-4, betas (0.9, 0.999), batch 32, actor 26-512-256-2 tanh, critic (26+2)-512-256-1.
# Everything but `name` and `runner` is the OffPolicyRunner train cfg (pipeline.algorithms.build_train_cfg adds
# the shaping, which the runner applies: pipeline.runners.holdback).
name: ddpg
runner:                  # what the train stage drives (rollouts + updates, or replay chunks)
  class_name: pipeline.runners.off_policy_runner:OffPolicyRunner

num_warmup_steps: 1000   # env steps of uniform random actions before the policy acts and updates start
updates_per_step: 1      # gradient updates per vector env step
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]

algorithm:
  class_name: pipeline.algorithms.ddpg:DDPG
  gamma: 0.99
  tau: 0.005             # Polyak factor of the target networks
  learning_rate: 3.0e-4
  betas: [0.9, 0.999]
  batch_size: 32
  buffer_size: 500000    # the paper's 1000 episodes x 500 steps fit
  noise:
    type: gaussian       # gaussian: std | ou: theta, sigma, dt, mu
    std: 0.1

actor:
  hidden_dims: [512, 256]
  activation: tanh
  action_low: -1.0
  action_high: 1.0

critic:
  hidden_dims: [512, 256]
  activation: tanh
