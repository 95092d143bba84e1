# experiment=precision: the precision contrast (both arms train this matrix): PPO without shaping, ten seeds
algo: [ppo]
shaping: [none]
