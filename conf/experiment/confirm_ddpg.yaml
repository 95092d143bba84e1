# @package _global_
# The confirmatory DDPG study (issue 33), declared before any of its runs: reports/confirm_ddpg/DESIGN.md says why
# each number, and the report names the commit that fixed them. DDPG without and with the Lyapunov shaping in the
# paper's setting (experiment=paper) on fresh seeds (conf/report/matrix/confirm_ddpg.yaml) that no committed report
# used. One primary question, success from random free start poses, shaped against unshaped, asked in both
# directions (two-sided: shaping better or worse) with equivalence within the default ±3 pp, at alpha 0.05: the
# primary family holds this one question, so Holm's level is alpha itself. Every other measure is secondary and
# exploratory. `dvc exp run -S experiment=confirm_ddpg`; its report goes to reports/confirm_ddpg/.
defaults:
  - paper
experiment_name: confirm_ddpg
report:
  out_dir: ${reports_dir}/confirm_ddpg
  verdict:
    primary:
      group: random
      measure: success_rate
    alpha: 0.05
