# The tune stage: one Optuna study of eta per algorithm (pipeline.tune, conf/tune/eta.yaml), kept out of
# the default `dvc repro` (which runs ./dvc.yaml at the project root only). Run it with
#   dvc repro reports/tuning/dvc.yaml            both algorithms
#   dvc repro reports/tuning/dvc.yaml:tune@ppo   one
# optuna.db and mlflow.db are shared state the stage writes into, not outputs. The tune searches eta itself, so
# conf/shaping/lyapunov.yaml's eta is not a param of this stage (editing it reruns only the training cells).
vars:
  - ../../params.yaml

stages:
  tune:
    matrix:
      algo: ${report.matrix.algo}
    wdir: ../..
    cmd: >-
      python -m pipeline.tune env=${env.name} reward=${env.reward.name} experiment=${experiment_name}
      tune=${tune.name} algo=${item.algo} shaping=lyapunov train.progress=false
    deps:
      - artifacts/params_checked.txt
      - envs
      - pipeline/__init__.py
      - pipeline/algorithms
      - pipeline/checkpoint.py
      - pipeline/cli.py
      - pipeline/drive.py
      - pipeline/errors.py
      - pipeline/evaluate.py
      - pipeline/lock.py
      - pipeline/models.py
      - pipeline/outcomes.py
      - pipeline/paths.py
      - pipeline/policy_io.py
      - pipeline/precision.py
      - pipeline/recorder.py
      - pipeline/resume.py
      - pipeline/ros
      - pipeline/runners
      - pipeline/shaping.py
      - pipeline/tracking.py
      - pipeline/uri.py
      - pipeline/train.py
      - pipeline/tune.py
    params:
      - env
      - train
      - tune
      - conf/algo/${item.algo}.yaml:
      - conf/experiment/${experiment_name}.yaml:
    outs:
      - reports/tuning/${tune.name}-${item.algo}-lyapunov-${experiment_name}:
          cache: false
