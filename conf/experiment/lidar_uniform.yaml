# @package _global_
# One arm of the LiDAR layout comparison (reports/lidar_layout/, experiment=lidar_layout): the paper's setting with
# the beams at k * 2 pi / 24 (env.lidar.layout=uniform), PPO without shaping on the default ten seeds
# (report.matrix below). `dvc exp run -S experiment=lidar_uniform`, or
#   python -m pipeline.variant variant.stage=train experiment=lidar_uniform algo=ppo shaping=none (then =evaluate)
defaults:
  - paper
experiment_name: lidar_uniform
env:
  lidar:
    layout: uniform
report:
  out_dir: ${reports_dir}/lidar_uniform
  # One arm of the LiDAR layout comparison, PPO without shaping on the default ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
