# @package _global_
# The paper's setting on ten seeds disjoint from the default's (10-19, conf/report/matrix/replication.yaml):
# the same question asked of fresh seeds must get the same verdicts. Its report goes to reports/replication/.
defaults:
  - paper
experiment_name: replication
report:
  out_dir: ${reports_dir}/replication
