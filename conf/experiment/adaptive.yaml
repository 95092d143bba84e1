# @package _global_
# The paper's setting as a sequential study (python -m pipeline.adaptive experiment=adaptive): seeds 0-4 of every
# variant, then 5 more per interim for the comparisons AdaStop has not decided, at most 5 interims (25 seeds a
# side); its report, with the interims and AdaStop's primary verdicts, goes to reports/adaptive/.
defaults:
  - paper
experiment_name: adaptive
report:
  out_dir: ${reports_dir}/adaptive
