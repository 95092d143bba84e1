# PPO (rsl-rl-lib 5.5 OnPolicyRunner + pipeline.algorithms.ppo:ShapedPPO). Paper, Table 1 and poster:
# Adam lr 3e-4, betas (0.9, 0.999), clip 0.2, mini-batch 32, actor 26-512-256-2 tanh, critic 26-512-256-1.
# Everything but `name` and `runner` is rsl_rl's train cfg (pipeline.algorithms.build_train_cfg adds the shaping,
# which the runner applies: pipeline.runners.holdback).
name: ppo
runner:                  # what the train stage drives (rollouts + updates, or replay chunks)
  class_name: pipeline.runners.on_policy:OnPolicyRunner

num_steps_per_env: 257   # env steps per rollout and env; the last is look-ahead only: 256 are trained on
mini_batch_size: null     # set (e.g. 32, the paper's batch) to derive num_mini_batches from num_envs
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]

algorithm:
  class_name: pipeline.algorithms.ppo:ShapedPPO
  num_learning_epochs: 5  # rsl_rl default; the paper gives none. 10 doubles the update time (85% of training)
  num_mini_batches: 8    # 256 transitions x num_envs / 8 = 32 per mini-batch with one env (paper)
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.01
  learning_rate: 3.0e-4
  betas: [0.9, 0.999]
  schedule: fixed        # the paper's constant learning rate (rsl_rl's default is adaptive)
  desired_kl: 0.01
  max_grad_norm: 1.0
  use_clipped_value_loss: true
  normalize_advantage_per_mini_batch: false

actor:
  class_name: pipeline.algorithms.ppo:PaperMLPModel
  hidden_dims: [512, 256]
  activation: tanh
  last_activation: tanh  # Gaussian mean in [-1, 1]; samples outside are clipped by the env
  obs_normalization: false
  distribution_cfg:
    class_name: rsl_rl.modules:GaussianDistribution
    init_std: 1.0
    std_type: scalar

critic:
  class_name: pipeline.algorithms.ppo:PaperMLPModel
  hidden_dims: [512, 256]
  activation: tanh
  last_activation: null  # linear value head
  obs_normalization: false
