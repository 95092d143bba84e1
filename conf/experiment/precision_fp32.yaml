# @package _global_
# One arm of the precision comparison (reports/precision/, experiment=precision): the paper's setting with
# train.precision=fp32, PPO without shaping on the default ten seeds (report.matrix below).
#   python -m pipeline.variant variant.stage=train experiment=precision_fp32 algo=ppo shaping=none (then =evaluate)
defaults:
  - paper
experiment_name: precision_fp32
train:
  precision: fp32
report:
  out_dir: ${reports_dir}/precision_fp32
  # One arm of the precision comparison, PPO without shaping on the default ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
