# experiment=precision_fp32: one arm of the precision comparison, PPO without shaping on the default ten seeds
algo: [ppo]
shaping: [none]
