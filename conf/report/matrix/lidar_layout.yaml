# experiment=lidar_layout: the LiDAR layout contrast (both arms train this matrix): PPO without shaping, ten seeds
algo: [ppo]
shaping: [none]
