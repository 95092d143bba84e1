# @package _global_
# The paper's setting (Table 1): 1000 episodes, mini-batch 32, Adam lr 3e-4, betas (0.9, 0.999),
# eta = 0.4, networks 26-512-256-2 / 26-512-256-1 tanh (conf/algo/*.yaml, conf/shaping/*.yaml).
experiment_name: paper
train:
  episodes: 1000
  num_envs: 16
  checkpoint_every: 50
