# @package _global_
# Seconds, for tests and `dvc exp run -S experiment=smoke`: a handful of short episodes.
experiment_name: smoke
env:
  max_episode_steps: 40
train:
  episodes: 12
  num_envs: 4
  checkpoint_every: 4
  off_policy_chunk_steps: 16
algo:
  num_steps_per_env: 33
  num_warmup_steps: 64   # DDPG: start updating within the smoke budget
evaluate:
  episodes: 16
tune:
  budget: {episodes: 8, report_every: 4}
  eval: {episodes: 8}
report:
  # Every variant once, so the whole pipeline runs in a few minutes.
  matrix:
    seed: [0]
