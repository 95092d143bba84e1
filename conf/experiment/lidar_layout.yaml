# @package _global_
# Which LiDAR layout for the paper's stage 2? A contrast report (pipeline/report/arms.py) over two experiments
# that differ in env.lidar.layout alone: experiment=lidar_uniform (beam k at k * 2 pi / 24) and experiment=lidar_gazebo
# (k * 2 pi / 23, as Gazebo Classic spreads ROBOTIS's 24 samples over 0 -> 6.28319 rad), PPO without shaping on the
# same ten seeds. A report-only preset: train and evaluate both arms first, e.g.
#   for a in uniform gazebo; do for s in train evaluate; do
#     python -m pipeline.variant variant.stage=$s experiment=lidar_$a algo=ppo shaping=none; done; done
# then `python -m pipeline.report experiment=lidar_layout`; its report goes to reports/lidar_layout/.
defaults:
  - paper
experiment_name: lidar_layout
report:
  out_dir: ${reports_dir}/lidar_layout
  contrast:
    key: env.lidar.layout
    baseline: lidar_uniform
    treatment: lidar_gazebo
  # The LiDAR layout contrast (both arms train this matrix): PPO without shaping, ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
