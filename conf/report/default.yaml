# Report stage: the variants it compares (the DVC pipeline trains and evaluates exactly these) and how
# it summarises them. An experiment narrows the matrix in its own file, conf/experiment/<name>.yaml, under
# report.matrix (smoke: one seed, so `dvc exp run -S experiment=smoke` takes minutes): one file per experiment.
matrix:
  algo: [ppo, ddpg]            # conf/algo/<name>.yaml
  shaping: [none, lyapunov]    # conf/shaping/<name>.yaml; lyapunov_value, potential may be added
  # ten seeds per variant: a statistical choice, not a paper number (experiment=quick runs three)
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]

# pooled report: the runs of several experiments, [{experiment: <name>, seed: [...]}, ...], instead of this
# experiment's report.matrix.seed (conf/experiment/pooled.yaml); their seeds must not overlap, and their runs'
# configs may differ in nothing but the seed
sources: null
# contrast report: {key: <dotted config key>, baseline: <experiment>, treatment: <experiment>}, two experiments
# that trained and evaluated this matrix differing in that key and nothing else but the seed; the report tests the
# treatment against the baseline per variant with the verdicts below (conf/experiment/lidar_layout.yaml)
contrast: null
# per variant (<algo>-<shaping>), seeds instead of matrix.seed: experiment=adaptive stops adding seeds to a decided
# comparison, so its variants end with different counts
variant_seeds: {}
# what kind of study the report is, stated at its top (pipeline/report/design.py): null | exploratory (why: the
# reason its verdicts are not confirmatory) | confirmatory (commit: the git commit that fixed the design before any
# run, note: the design file in it; the report checks both against the git history and every run's MLflow record)
design:
  kind: null
  why: null
  commit: null
  note: null
out_dir: ${reports_dir}      # report.md, metrics.json and results/ (figures, tables, plot series)
window: 20                   # episodes in the trailing moving average of the reward curves and Table 2
confidence: 0.95             # level of the curve bands (t over seeds) and of rliable's bootstrap CIs
rliable:                     # IQM / mean CIs and profile bands (stratified bootstrap)
  reps: 2000                 # bootstrap resamples per quantity
  seed: 0                    # seeds each quantity's resampling: the same inputs give the same report
failing:                     # seeds that fail, per arm, on the primary measure (pipeline/report/failing.py)
  below: 0.8                 # a seed fails below this value of it (above, for a lower-is-better measure)
  content: 0.9               # the tolerance interval: where this share of all seeds lies ...
  confidence: 0.95           # ... with this confidence (nonparametric: order statistics of the seeds)
verdict:                     # what the report concludes (pipeline/report/hypotheses.py)
  # the question each algorithm's study is for, declared before the data: tested with Holm at family-wise
  # `alpha` among the algorithms' primaries only; every other (group, measure) is secondary, exploratory, in a
  # Holm family of its own, so adding or dropping a secondary measure never moves a primary verdict
  primary:
    group: random              # an evaluation start mode of evaluate.starts (or train)
    measure: success_rate      # a key of MEASURES (pipeline/report/measures.py)
  alpha: 0.05                  # family-wise error of each family (primaries; secondaries)
  # equivalence margins of the shaped - unshaped shift, per measure key: "equivalent within +-delta" where both
  # one-sided rank tests at the margins reject (TOST); a measure without one can only be better, worse or
  # inconclusive
  margins:
    success_rate:
      delta: 0.03
      why: >-
        3 pp, twice the binomial sd of one run's rate over its 200 evaluation episodes near 95% success
        (sqrt(0.95 * 0.05 / 200) = 1.5 pp): a smaller shift is within a seed's own evaluation noise
    collision_rate:
      delta: 0.03
      why: the success rate's margin, since at these rates nearly every failure is a collision
    spl:
      delta: 0.03
      why: the success rate's 3 pp, on SPL's same 0-1 scale (SPL is success weighted by path efficiency)
    return_auc:
      delta: 0.25
      why: >-
        a quarter of one goal's pay per episode on the normalised return scale, (R + 150) / 350, where
        the seeds of one variant spread by about 1
  # an inconclusive question prints the seeds a side it would need: the smallest count in `grid` at which
  # `sims` studies drawn with replacement from the observed seeds decide it (its lean: a difference on the
  # observed side, or equivalence) at Holm's first-step level in at least `target` of them (power at the
  # observed effect), and the same with each study drawn from a resample of the seeds (assurance: the effect's
  # own uncertainty counted); a grid in steps of 5 to 60, so "~40" is not a jump from 30
  power:
    target: 0.8
    sims: 400
    grid: [5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60, 70, 80, 90, 100, 120, 150]
