# @package _global_
# experiment=td3_tuned on ten seeds disjoint from its own (10-19, report.matrix below).
# td3_tuned's two settings were chosen on seed 0, which is among its reported seeds 0-9; these seeds took no
# part in the choice, so its success figures and verdicts must hold here too. Report in reports/td3_tuned_replication/.
defaults:
  - td3_tuned
experiment_name: td3_tuned_replication
report:
  out_dir: ${reports_dir}/td3_tuned_replication
  # Td3_tuned's matrix on ten seeds disjoint from its 0-9
  matrix:
    algo: [td3]
    shaping: [none, lyapunov]
    seed: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
