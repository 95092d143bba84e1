# experiment=lidar_gazebo: one arm of the LiDAR layout comparison, PPO without shaping on the default ten seeds
algo: [ppo]
shaping: [none]
