# @package _global_
# The paper's setting on 3 seeds (report.matrix below), for a quick look: `dvc exp run -S experiment=quick`.
# Three seeds rarely resolve a shaping effect (the report says so); the default `paper` runs ten.
defaults:
  - paper
experiment_name: quick
report:
  out_dir: ${reports_dir}/quick
  # The paper's setting on three seeds
  matrix:
    seed: [0, 1, 2]
