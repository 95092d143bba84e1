# SAC (pipeline.algorithms.sac:SAC + pipeline.runners.OffPolicyRunner): Haarnoja, Zhou, Abbeel & Levine,
# "Soft Actor-Critic: Off-Policy Maximum Entropy Deep RL with a Stochastic Actor", ICML 2018, with the
# learned temperature of Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018.
# Squashed Gaussian policy, twin soft critics with Polyak targets (no target policy); everything else
# is the DDPG paper's setup (conf/algo/ddpg.yaml): Adam lr 3e-4, betas (0.9, 0.999), batch 32,
# actor 26-512-256-(2 means + 2 log-stds) tanh, each critic (26+2)-512-256-1 tanh.
# Everything but `name` and `runner` is the OffPolicyRunner train cfg (pipeline.algorithms.build_train_cfg adds
# the shaping, which the runner applies: pipeline.runners.holdback).
name: sac
runner:
  class_name: pipeline.runners.off_policy_runner:OffPolicyRunner

num_warmup_steps: 1000   # env steps of uniform random actions before the policy acts and updates start
updates_per_step: 1      # gradient updates per vector env step
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]

algorithm:
  class_name: pipeline.algorithms.sac:SAC
  gamma: 0.99
  tau: 0.005             # Polyak factor of the target critics
  learning_rate: 3.0e-4  # actor, critics and temperature
  betas: [0.9, 0.999]
  batch_size: 32
  buffer_size: 500000    # the paper's 1000 episodes x 500 steps fit
  # Initial temperature. 0.2 rather than 1.0: with 2 actions in [-1, 1] the entropy bonus -alpha * log pi
  # is ~1.4 alpha per step, worth ~140 alpha in a soft value at gamma 0.99; at alpha = 1 that rivals the
  # +200 goal / -150 collision rewards (the progress term is at most ~5 per step) and the temperature,
  # whose log moves ~lr = 3e-4 per update, would need thousands of updates to come down. 0.2 (the fixed
  # alpha of common SAC baselines) keeps the bonus small next to the task rewards from the start.
  init_alpha: 0.2
  target_entropy: null   # entropy target of the learned temperature; null: -|A| = -2
  # no `noise`: SAC explores by sampling its own policy

actor:
  hidden_dims: [512, 256]
  activation: tanh
  action_low: -1.0
  action_high: 1.0

critic:                  # each of the two critics (TwinCritic)
  hidden_dims: [512, 256]
  activation: tanh
