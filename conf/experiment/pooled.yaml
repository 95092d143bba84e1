# @package _global_
# One report over the paper's seeds 0-9 (experiment=paper) and the replication's 10-19 (experiment=replication):
# 20 seeds a side, the same configs. A report-only preset: train and evaluate both sources first (dvc repro, and
# dvc exp run -S experiment=replication), then `python -m pipeline.report experiment=pooled`. It reads their run
# dirs in place; it refuses overlapping seeds and sources whose runs differ in anything but the seed.
defaults:
  - paper
experiment_name: pooled
report:
  out_dir: ${reports_dir}/pooled
  design:
    kind: exploratory
    why: >-
      it was added after both 10-seed reports (paper, seeds 0-9; replication, seeds 10-19) came back inconclusive
      for DDPG, and re-tests seeds 0-9 without spending error for that second look: DDPG's raw p of 0.0176 passes
      an O'Brien-Fleming two-look boundary and fails a Pocock one. Its verdicts are hypotheses; experiment=confirm_ddpg
      (reports/confirm_ddpg/, seeds 20-69, its design committed before its runs) is the confirmatory test of DDPG's
      primary question.
  sources:
    - {experiment: paper, seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}
    - {experiment: replication, seed: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]}
