# TD3 (pipeline.algorithms.td3:TD3 + pipeline.runners.OffPolicyRunner): Fujimoto, van Hoof & Meger,
# "Addressing Function Approximation Error in Actor-Critic Methods", ICML 2018. Twin critics with a
# clipped double-Q target, target policy smoothing and delayed actor/target updates; everything else is
# the DDPG paper's setup (conf/algo/ddpg.yaml): Adam lr 3e-4, betas (0.9, 0.999), batch 32,
# actor 26-512-256-2 tanh, each critic (26+2)-512-256-1 tanh.
# Everything but `name` and `runner` is the OffPolicyRunner train cfg (pipeline.algorithms.build_train_cfg adds
# the shaping, which the runner applies: pipeline.runners.holdback).
# These are the paper's DDPG budget (one critic step per vector step) and the TD3 paper's N(0, 0.1) exploration,
# as experiment=four_algos compares them; within 1000 episodes they leave many seeds turning on the spot.
# experiment=td3_tuned (conf/experiment/td3_tuned.yaml) doubles both and says why.
name: td3
runner:
  class_name: pipeline.runners.off_policy_runner:OffPolicyRunner

num_warmup_steps: 1000   # env steps of uniform random actions before the policy acts and updates start
updates_per_step: 1      # gradient updates (critic steps) per vector env step
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]

algorithm:
  class_name: pipeline.algorithms.td3:TD3
  gamma: 0.99
  tau: 0.005             # Polyak factor of the target networks (moved on actor steps only)
  learning_rate: 3.0e-4
  betas: [0.9, 0.999]
  batch_size: 32
  buffer_size: 500000    # the paper's 1000 episodes x 500 steps fit
  policy_delay: 2        # critic updates per actor + target update (TD3 paper: d = 2)
  target_noise: 0.2      # sigma of the target policy smoothing noise, x action_scale (TD3 paper)
  noise_clip: 0.5        # c, the smoothing noise is clipped to [-c, c] x action_scale (TD3 paper)
  noise:
    type: gaussian       # exploration: gaussian: std | ou: theta, sigma, dt, mu (TD3 paper: N(0, 0.1))
    std: 0.1

actor:
  hidden_dims: [512, 256]
  activation: tanh
  action_low: -1.0
  action_high: 1.0

critic:                  # each of the two critics (TwinCritic)
  hidden_dims: [512, 256]
  activation: tanh
