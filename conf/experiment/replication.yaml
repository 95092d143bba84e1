# @package _global_
# The paper's setting on ten seeds disjoint from the default's (10-19, report.matrix below):
# the same question asked of fresh seeds must get the same verdicts. Its report goes to reports/replication/.
defaults:
  - paper
experiment_name: replication
report:
  out_dir: ${reports_dir}/replication
  # Ten seeds disjoint from the default matrix's 0-9
  matrix:
    seed: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
