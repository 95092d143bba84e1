# Optuna study over the Lyapunov shaping's eta (pipeline.tune). One study per algo x shaping x experiment;
# `python -m pipeline.tune algo=ddpg` tunes DDPG. A trial trains `budget.episodes` (not the paper's 1000:
# see README "Tuning η and sweeping" for the cost) and is evaluated every `budget.report_every` episodes.
name: eta
study_name: ${tune.name}-${algo.name}-${shaping.name}-${experiment_name}
storage: sqlite:///optuna.db    # any RDB URL (postgresql://..., mysql://...) for workers on many machines
n_trials: 20                    # the study's total of finished (COMPLETE + PRUNED) trials; a rerun tops it up
seed: 0                         # TPE sampler seed; trial k draws from the stream (seed, k)

# search space: Optuna parameter name -> config key it sets and its distribution
#   float: low, high[, log, step] | int: low, high[, log, step] | categorical: choices
space:
  eta: {key: shaping.eta, type: float, low: 0.0, high: 1.0}
enqueue:                        # trials run first with these parameters (the paper's eta, for comparison)
  - {eta: 0.4}

sampler:                        # optuna.samplers.TPESampler keyword arguments
  n_startup_trials: 5           # random trials before TPE models the objective
  constant_liar: true           # workers in parallel avoid suggesting what a running trial is trying

pruner:
  name: median                  # median | hyperband | threshold | none; kwargs from the entry of that name
  median: {n_startup_trials: 4, n_warmup_steps: 100}        # steps are training episodes (prunes from 100 on)
  hyperband: {min_resource: "${tune.budget.report_every}", max_resource: "${tune.budget.episodes}", reduction_factor: 3}
  threshold: {lower: 0.0}       # prunes a trial whose objective falls below `lower`

budget:
  episodes: 300                 # training episodes per trial (train.episodes)
  report_every: 50              # episodes between intermediate evaluations (train.checkpoint_every)

eval:                           # the objective's evaluation: single-goal episodes, deterministic policy
  episodes: 64
  backend: batched              # fast engine for intermediate points (the evaluate stage uses pybullet)
  seed: 200000                  # the same episodes for every trial; apart from training and evaluate seeds

# objective = success_rate + tie_break * clip(return_mean / return_scale, -1, 1): the return only breaks
# ties, since tie_break < 1 / (2 * eval.episodes) is less than half of one episode's success
objective:
  tie_break: 1.0e-4
  return_scale: 1000.0

heartbeat:                      # a dead worker's trial is failed after grace_s and retried (max_retry)
  interval_s: 30
  grace_s: 120
  max_retry: 1

run_dir: ${artifacts_dir}/tune/${tune.study_name}    # trial k trains into <run_dir>/trial-<k>
out_dir: ${reports_dir}/tuning/${tune.study_name}
mlflow_experiment: lyapnav-tune-${experiment_name}   # parent run (the study) and its trials' child runs
