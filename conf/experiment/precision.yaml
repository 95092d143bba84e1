# @package _global_
# Does train.precision=bf16 change the results? A contrast report (pipeline/report/arms.py) over two experiments
# that differ in train.precision alone: experiment=precision_fp32 and experiment=precision_bf16 (each update under
# torch.autocast(bfloat16), pipeline/precision.py), PPO without shaping on the same ten seeds: PPO is where bf16
# pays on a CPU without AMX (python benchmarks/train_profile.py --precision fp32 bf16). A report-only preset: train
# and evaluate both arms first, e.g.
#   for a in fp32 bf16; do for s in train evaluate; do
#     python -m pipeline.variant variant.stage=$s experiment=precision_$a algo=ppo shaping=none; done; done
# then `python -m pipeline.report experiment=precision`; its report goes to reports/precision/.
defaults:
  - paper
experiment_name: precision
report:
  out_dir: ${reports_dir}/precision
  contrast:
    key: train.precision
    baseline: precision_fp32
    treatment: precision_bf16
  # The precision contrast (both arms train this matrix): PPO without shaping, ten seeds
  matrix:
    algo: [ppo]
    shaping: [none]
