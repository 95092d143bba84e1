# lyapnav's primary config: every stage composes env (+ reward), and reads what it needs.
defaults:
  - env: turtlebot3_stage2
  - reward: progress
  - algo: ppo
  - shaping: lyapunov
  - tracking: mlflow
  - report: default
  - tune: eta
  - drive: burger
  - ros_world: default
  - _self_
  - experiment: paper
  - override hydra/job_logging: stdout

seed: 0
backend: batched       # engine for training: batched | pybullet (evaluation always uses pybullet)
device: cpu
artifacts_dir: artifacts
reports_dir: reports

experiment_name: default   # set by each conf/experiment/*.yaml
resume: false              # true: continue run_dir's checkpoint into the same MLflow run

train:
  episodes: 1000           # budget in finished episodes (paper, Table 1) ...
  env_steps: null          # ... or in env steps: set exactly one
  num_envs: 16             # parallel envs on the training engine
  checkpoint_every: 50     # episodes between atomic checkpoints
  off_policy_chunk_steps: 64  # off-policy runners: vector steps between progress / NaN checks
  torch_threads: 1
  precision: fp32          # fp32 | bf16: each update under torch.autocast(bfloat16), weights and rollouts float32
                           # (opt-in: pays on CPUs with AMX; pipeline/precision.py, reports/precision/)
  progress: true           # tqdm bar on stderr
  overwrite: false         # true: replace run_dir's previous run (a folder with our run.json; no other is ever deleted)
  run_dir: ${artifacts_dir}/runs/${experiment_name}/${algo.name}-${shaping.name}/s${seed}

evaluate:
  run_dir: null            # a train run dir; default: train.run_dir of this config
  model_uri: null          # or an MLflow model to evaluate instead: models:/lyapnav-<algo>-<shaping>/<version|latest>, runs:/<id>/policy
  out_dir: null            # default: <artifacts_dir>/eval/<experiment_name>/<algo>-<shaping>/s<seed>, beside the run (its dir is the train stage's DVC output)
  episodes: 200            # single-goal episodes per start mode, all at once (one per env); why 200:
                           # python benchmarks/eval_power.py (README, "How many evaluation episodes")
  starts:                  # one evaluation per start mode, each its own table in the report
    origin: {random_start: false, seed_offset: 100000}   # ROBOTIS spawn (0, 0, 0) to grid goals
    random: {random_start: true, seed_offset: 300000}    # random free poses to grid goals >= 1 m away
  # episodes of a start mode use its seed_offset + seed: never a training seed, nor tune's 200000
  backend: pybullet        # the reference engine, whichever engine trained the policy
  engine: env              # env: the episodes on evaluate.backend in this process | ros2: through ROS 2 topics, the
                           # policy as pipeline.drive runs it, against a robot already on the graph (python -m
                           # pipeline.ros_world, or Gazebo); README, "On a robot"
  ros2_timeout_s: 30.0     # engine ros2: s of wall time to wait for the robot's topics and services
  trajectories: 8          # episodes drawn in each trajectories_<start>.png (random layouts: 1)
  worlds: []               # more worlds than the train world, each from every start mode: conf/env names
                           # (turtlebot3_stage3, ...) or heldout (the train world's held-out random layouts)

variant:                   # python -m pipeline.variant: one stage for every seed of report.matrix.seed
  stage: train             # train | evaluate
  jobs: null               # worker processes; null: one per core (launcher ray: one per CPU of the cluster)
  launcher: local          # local: forked workers on this machine | ray: one task per cell on a Ray cluster
                           # (pip install -e ".[cluster]"; README, "More than one machine")
  ray_address: null        # launcher ray: the cluster; null: $RAY_ADDRESS, else auto (`ray start --head` here)

adaptive:                  # python -m pipeline.adaptive: seeds in groups until every primary question is decided
  group: 5                 # seeds per variant per interim (interim k: first_seed + k * group, ...)
  interims: 5              # at most; AdaStop calls what is open after the last one "equal"
  first_seed: 0
  permutations: 10000      # AdaStop's B, random permutations per interim (all of them where there are fewer)
  seed: 0                  # AdaStop's permutation generator: the same values give the same decisions

build_world:
  out_dir: ${artifacts_dir}/world
  figure: ${reports_dir}/figures/world.png
  # the pose and goal drawn in world.png (the paper's Fig. 2 shows the robot near the centre)
  pose: [-0.2, -0.1, 0.6]
  goal: [1.0, 1.0]

hydra:
  run:
    dir: .
  output_subdir: null   # stages write only their declared outputs (nothing half-written on bad input)
  job:
    chdir: false
    config:
      override_dirname:
        # the keys that hold a URI name no folder: Hydra gets their redaction (pipeline.cli.hide_uris), which
        # has no place in a path either
        exclude_keys: [tracking.uri, tune.storage, evaluate.model_uri, drive.model_uri, variant.ray_address]
