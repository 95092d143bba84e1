# The pipeline: params (check) -> build_world, train (algo x shaping x seed) -> evaluate (same) -> report.
#   dvc repro                          the default experiment (paper: 2 algos x 2 shapings x 10 seeds)
#   dvc exp run -S experiment=smoke    another preset: DVC recomposes params.yaml from conf/ first
# params.yaml is composed from conf/ (dvc exp run does it; before a plain `dvc repro` after editing conf/,
# run `python -m pipeline.params`); never edit it. Every stage gets the config-group choices that
# params.yaml names and composes conf/ itself, so the first stage checks the two agree.
# The MLflow store (mlflow.db, mlruns/) is shared state the stages write into, not a DVC output.
# A stage's deps name every project module its command runs (its transitive imports, lazy ones and the
# modules conf/ names by class_name included), and nothing else of envs/ or pipeline/: tests/pipeline/test_dvc.py
# fails on a module missing here, so `dvc repro` cannot keep results that today's code would not produce.

stages:
  params:
    cmd: python -m pipeline.params --check --token artifacts/params_checked.txt
    deps:
      - conf
      - params.yaml
      - envs
      - pipeline/__init__.py
      - pipeline/cli.py
      - pipeline/errors.py
      - pipeline/params.py
      - pipeline/uri.py
    outs:
      - artifacts/params_checked.txt:
          cache: false

  build_world:
    cmd: >-
      python -m pipeline.build_world env=${env.name} reward=${env.reward.name} experiment=${experiment_name}
    deps:
      - artifacts/params_checked.txt
      - envs
      - pipeline/__init__.py
      - pipeline/build_world.py
      - pipeline/cli.py
      - pipeline/errors.py
      - pipeline/lock.py
      - pipeline/uri.py
    params:
      - env
      - build_world
    outs:
      - artifacts/world
      - reports/figures/world.png:
          cache: false

  # one stage per variant (algo x shaping); its seeds (report.matrix.seed) run in a process pool, one per core
  train:
    matrix:
      algo: ${report.matrix.algo}
      shaping: ${report.matrix.shaping}
    cmd: >-
      python -m pipeline.variant variant.stage=train env=${env.name} reward=${env.reward.name}
      experiment=${experiment_name} algo=${item.algo} shaping=${item.shaping} train.progress=false
    deps:
      - artifacts/params_checked.txt
      - envs
      - pipeline/__init__.py
      - pipeline/algorithms
      - pipeline/cells.py
      - pipeline/checkpoint.py
      - pipeline/cli.py
      - pipeline/errors.py
      - pipeline/lock.py
      - pipeline/models.py
      - pipeline/params.py
      - pipeline/paths.py
      - pipeline/policy_io.py
      - pipeline/precision.py
      - pipeline/recorder.py
      - pipeline/resume.py
      - pipeline/runners
      - pipeline/shaping.py
      - pipeline/tracking.py
      - pipeline/uri.py
      - pipeline/train.py
      - pipeline/variant.py
    params:
      - env
      - train
      - backend
      - device
      - report.matrix.seed
      # the variant's own configs and the preset that may override them: a change reruns only these cells
      - conf/algo/${item.algo}.yaml:
      - conf/shaping/${item.shaping}.yaml:
      - conf/experiment/${experiment_name}.yaml:
    outs:
      - artifacts/runs/${experiment_name}/${item.algo}-${item.shaping}

  evaluate:
    matrix:
      algo: ${report.matrix.algo}
      shaping: ${report.matrix.shaping}
    cmd: >-
      python -m pipeline.variant variant.stage=evaluate env=${env.name} reward=${env.reward.name}
      experiment=${experiment_name} algo=${item.algo} shaping=${item.shaping}
    deps:
      - artifacts/params_checked.txt
      - artifacts/runs/${experiment_name}/${item.algo}-${item.shaping}
      - envs
      - pipeline/__init__.py
      - pipeline/cells.py
      - pipeline/cli.py
      - pipeline/drive.py
      - pipeline/errors.py
      - pipeline/evaluate.py
      - pipeline/lock.py
      - pipeline/models.py
      - pipeline/outcomes.py
      - pipeline/params.py
      - pipeline/paths.py
      - pipeline/policy_io.py
      - pipeline/resume.py
      - pipeline/ros
      - pipeline/tracking.py
      - pipeline/uri.py
      - pipeline/variant.py
    params:
      - env
      - evaluate
      - report.matrix.seed
    outs:
      - artifacts/eval/${experiment_name}/${item.algo}-${item.shaping}

  report:
    cmd: >-
      python -m pipeline.report env=${env.name} reward=${env.reward.name} experiment=${experiment_name}
    deps:
      - artifacts/params_checked.txt
      - artifacts/runs/${experiment_name}
      - artifacts/eval/${experiment_name}
      - reports/figures/world.png
      - envs
      - pipeline/__init__.py
      - pipeline/cells.py
      - pipeline/cli.py
      - pipeline/errors.py
      - pipeline/lock.py
      - pipeline/outcomes.py
      - pipeline/params.py
      - pipeline/paths.py
      - pipeline/report
      - pipeline/resume.py
      - pipeline/tracking.py
      - pipeline/uri.py
    params:
      - report
      - experiment_name
    outs:
      - ${report.out_dir}/report.md:
          cache: false
      - ${report.out_dir}/results:
          cache: false
    metrics:
      - ${report.out_dir}/metrics.json:
          cache: false

plots:
  # one series per variant: the seed-mean smoothed return and its confidence band
  - reports/results/curves:
      x: episode
      y: return_smoothed_mean
      title: Episode return (moving average, mean over seeds)
      x_label: episode
      y_label: return
