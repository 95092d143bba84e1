# @package _global_
# The confirmatory DDPG study (issue 33), declared before any of its runs: reports/confirm_ddpg/DESIGN.md says why
# each number, and the report names the commit that fixed them. DDPG without and with the Lyapunov shaping in the
# paper's setting (experiment=paper) on fresh seeds (report.matrix below) that no committed report
# used. One primary question, success from random free start poses, shaped against unshaped, asked in both
# directions (two-sided: shaping better or worse) with equivalence within the default ±3 pp, at alpha 0.05: the
# primary family holds this one question, so Holm's level is alpha itself. Every other measure is secondary and
# exploratory. `dvc exp run -S experiment=confirm_ddpg`; its report goes to reports/confirm_ddpg/.
defaults:
  - paper
experiment_name: confirm_ddpg
report:
  out_dir: ${reports_dir}/confirm_ddpg
  # the commit that fixed this design (config, seeds, alpha, sizing) before any of its runs; the report checks that
  # every run was trained from code containing it and started after it
  design:
    kind: confirmatory
    commit: 4a82455
    note: reports/confirm_ddpg/DESIGN.md
  # DDPG only, without and with shaping, on 50 fresh seeds a side (20-69; every committed report used seeds 0-19),
  # sized by assurance in reports/confirm_ddpg/DESIGN.md
  matrix:
    algo: [ddpg]
    shaping: [none, lyapunov]
    seed: [20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47,
           48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65, 66, 67, 68, 69]
  verdict:
    primary:
      group: random
      measure: success_rate
    alpha: 0.05
