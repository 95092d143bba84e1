# @package _global_
# One arm of the LiDAR layout comparison (reports/lidar_layout/, experiment=lidar_layout): the paper's setting with
# the beams at k * 2 pi / 23, as Gazebo Classic spreads them (env.lidar.layout=gazebo), PPO without shaping on the
# default ten seeds (report.matrix below). `dvc exp run -S experiment=lidar_gazebo`, or
#   python -m pipeline.variant variant.stage=train experiment=lidar_gazebo algo=ppo shaping=none (then =evaluate)
defaults:
  - paper
experiment_name: lidar_gazebo
env:
  lidar:
    layout: gazebo
report:
  out_dir: ${reports_dir}/lidar_gazebo
  # One arm of the LiDAR layout comparison, PPO without shaping on the default ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
