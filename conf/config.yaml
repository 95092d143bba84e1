# lyapnav's primary config: every stage composes env (+ reward), and reads what it needs.
defaults:
  - env: turtlebot3_stage2
  - reward: progress
  - _self_
  - override hydra/job_logging: stdout

seed: 0
backend: batched       # engine for training: batched | pybullet (evaluation always uses pybullet)
device: cpu
artifacts_dir: artifacts
reports_dir: reports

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
