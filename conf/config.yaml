# lyapnav's primary config: every stage composes env (+ reward), and reads what it needs.
defaults:
  - env: turtlebot3_stage2
  - reward: progress
  - algo: ppo
  - shaping: lyapunov
  - tracking: mlflow
  - report: default
  - tune: eta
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
  ddpg_chunk_steps: 64     # DDPG: vector steps between progress / NaN checks
  torch_threads: 1
  progress: true           # tqdm bar on stderr
  run_dir: ${artifacts_dir}/runs/${experiment_name}/${algo.name}-${shaping.name}-s${seed}

evaluate:
  run_dir: null            # a train run dir; default: train.run_dir of this config
  out_dir: null            # default: <artifacts_dir>/eval/<experiment_name>/<run name>, beside the run (its dir is the train stage's DVC output)
  episodes: 200            # single-goal episodes, all at once (one per env)
  seed_offset: 100000      # episodes use seed_offset + seed: never a training seed
  backend: pybullet        # the reference engine, whichever engine trained the policy
  trajectories: 8          # episodes drawn in trajectories.png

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
