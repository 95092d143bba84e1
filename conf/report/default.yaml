# Report stage: the variants it compares (the DVC pipeline trains and evaluates exactly these) and how
# it summarises them. conf/report/matrix/<experiment>.yaml, where one exists, narrows the matrix for
# that experiment preset (smoke: one seed, so `dvc exp run -S experiment=smoke` takes minutes).
defaults:
  - _self_
  - optional matrix: ${experiment}

matrix:
  algo: [ppo, ddpg]            # conf/algo/<name>.yaml
  shaping: [none, lyapunov]    # conf/shaping/<name>.yaml; lyapunov_value, potential may be added
  # ten seeds per variant: a statistical choice, not a paper number (experiment=quick runs three)
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]

out_dir: ${reports_dir}      # report.md, metrics.json and results/ (figures, tables, plot series)
window: 20                   # episodes in the trailing moving average of the reward curves and Table 2
confidence: 0.95             # level of the curve bands (t over seeds) and of rliable's bootstrap CIs
rliable:                     # IQM / mean CIs and profile bands (stratified bootstrap)
  reps: 2000                 # bootstrap resamples per quantity
  seed: 0                    # seeds each quantity's resampling: the same inputs give the same report
verdict:                     # what "shaping better / worse" reads: the P(improvement) interval
  familywise: true           # Bonferroni over the report's comparisons: each CI at 1 - (1 - confidence) / count
  reps: 10000                # resamples of each P(improvement) (its far tails need more than report.rliable.reps)
