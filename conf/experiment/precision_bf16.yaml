# @package _global_
# One arm of the precision comparison (reports/precision/, experiment=precision): the paper's setting with
# train.precision=bf16, PPO without shaping on the default ten seeds (report.matrix below).
#   python -m pipeline.variant variant.stage=train experiment=precision_bf16 algo=ppo shaping=none (then =evaluate)
defaults:
  - paper
experiment_name: precision_bf16
train:
  precision: bf16
report:
  out_dir: ${reports_dir}/precision_bf16
  # One arm of the precision comparison, PPO without shaping on the default ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
