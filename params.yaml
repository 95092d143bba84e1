env:
  name: turtlebot3_stage2
  arena:
    interior: 3.7
    wall_thickness: 0.15
    wall_height: 0.5
  obstacles:
    radius: 0.15
    height: 0.5
    positions:
    - - 0.6
      - 0.6
    - - 0.6
      - -0.6
    - - -0.6
      - 0.6
    - - -0.6
      - -0.6
    shapes: []
  goal:
    reach_distance: 0.2
    on_reach: respawn
    on_failure: keep
    marker_size: 0.5
    first:
    - 0.6
    - 0.0
    grid:
      low: -1.2
      high: 1.2
      step: 0.1
    obstacle_clearance: 0.4
    origin_clearance: 0.4
    min_separation: 1.0
    exclude_centres: null
    points: null
  robot:
    radius: 0.105
    wheel_separation: 0.16
    wheel_radius: 0.033
    v_min: 0.0
    v_max: 0.22
    w_max: 2.84
    spawn:
    - 0.0
    - 0.0
    - 0.0
    randomize_spawn: false
    spawn_clearance: 0.35
  lidar:
    beams: 24
    layout: uniform
    range_min: 0.12
    range_max: 3.5
    noise_std: 0.0
    mount_offset: 0.0
    height: 0.172
  control_dt: 0.2
  max_episode_steps: 500
  collision_range: 0.13
  observation:
    obstacle_info: false
  pybullet:
    env_spacing: 5.0
    collision: mesh
    mesh_segments: 256
  layout:
    randomize: false
    stream: train
    circles:
      count:
      - 2
      - 5
      radius:
      - 0.1
      - 0.2
    boxes:
      count:
      - 0
      - 2
      length:
      - 0.4
      - 1.0
      width:
      - 0.1
      - 0.2
      yaw:
      - -3.1416
      - 3.1416
    clearance: 0.35
    keep_clear: 0.5
    goal_clearance: 0.35
    height: 0.5
  reward:
    name: progress
    terms:
      progress:
        fn: progress
        weight: 5.0
        params: {}
      goal:
        fn: goal_reached
        weight: 200.0
        params: {}
      collision:
        fn: collision
        weight: -150.0
        params: {}
algo:
  name: ppo
  runner:
    class_name: pipeline.runners.on_policy:OnPolicyRunner
  num_steps_per_env: 257
  mini_batch_size: null
  check_for_nan: true
  obs_groups:
    actor:
    - policy
    critic:
    - policy
  algorithm:
    class_name: pipeline.algorithms.ppo:ShapedPPO
    num_learning_epochs: 5
    num_mini_batches: 8
    clip_param: 0.2
    gamma: 0.99
    lam: 0.95
    value_loss_coef: 1.0
    entropy_coef: 0.01
    learning_rate: 0.0003
    betas:
    - 0.9
    - 0.999
    schedule: fixed
    desired_kl: 0.01
    max_grad_norm: 1.0
    use_clipped_value_loss: true
    normalize_advantage_per_mini_batch: false
  actor:
    class_name: pipeline.algorithms.ppo:PaperMLPModel
    hidden_dims:
    - 512
    - 256
    activation: tanh
    last_activation: tanh
    obs_normalization: false
    distribution_cfg:
      class_name: rsl_rl.modules:GaussianDistribution
      init_std: 1.0
      std_type: scalar
  critic:
    class_name: pipeline.algorithms.ppo:PaperMLPModel
    hidden_dims:
    - 512
    - 256
    activation: tanh
    last_activation: null
    obs_normalization: false
shaping:
  name: lyapunov
  eta: 0.4
tracking:
  uri: sqlite:///mlflow.db
  experiment: lyapnav-paper
  model: register
report:
  matrix:
    algo:
    - ppo
    - ddpg
    shaping:
    - none
    - lyapunov
    seed:
    - 0
    - 1
    - 2
    - 3
    - 4
    - 5
    - 6
    - 7
    - 8
    - 9
  sources: null
  contrast: null
  variant_seeds: {}
  design:
    kind: null
    why: null
    commit: null
    note: null
  out_dir: reports
  window: 20
  confidence: 0.95
  rliable:
    reps: 2000
    seed: 0
  failing:
    below: 0.8
    content: 0.9
    confidence: 0.95
  verdict:
    primary:
      group: random
      measure: success_rate
    alpha: 0.05
    margins:
      success_rate:
        delta: 0.03
        why: '3 pp, twice the binomial sd of one run''s rate over its 200 evaluation
          episodes near 95% success (sqrt(0.95 * 0.05 / 200) = 1.5 pp): a smaller
          shift is within a seed''s own evaluation noise'
      collision_rate:
        delta: 0.03
        why: the success rate's margin, since at these rates nearly every failure
          is a collision
      spl:
        delta: 0.03
        why: the success rate's 3 pp, on SPL's same 0-1 scale (SPL is success weighted
          by path efficiency)
      return_auc:
        delta: 0.25
        why: a quarter of one goal's pay per episode on the normalised return scale,
          (R + 150) / 350, where the seeds of one variant spread by about 1
    power:
      target: 0.8
      sims: 400
      grid:
      - 5
      - 10
      - 15
      - 20
      - 25
      - 30
      - 35
      - 40
      - 45
      - 50
      - 55
      - 60
      - 70
      - 80
      - 90
      - 100
      - 120
      - 150
tune:
  name: eta
  study_name: eta-ppo-lyapunov-paper
  storage: sqlite:///optuna.db
  n_trials: 20
  seed: 0
  space:
    eta:
      key: shaping.eta
      type: float
      low: 0.0
      high: 1.0
  enqueue:
  - eta: 0.4
  sampler:
    n_startup_trials: 5
    constant_liar: true
  pruner:
    name: median
    median:
      n_startup_trials: 4
      n_warmup_steps: 100
    hyperband:
      min_resource: 50
      max_resource: 300
      reduction_factor: 3
    threshold:
      lower: 0.0
  budget:
    episodes: 300
    report_every: 50
  eval:
    episodes: 64
    backend: batched
    seed: 200000
  objective:
    tie_break: 0.0001
    return_scale: 1000.0
  heartbeat:
    interval_s: 30
    grace_s: 120
    max_retry: 1
  run_dir: artifacts/tune/eta-ppo-lyapunov-paper
  out_dir: reports/tuning/eta-ppo-lyapunov-paper
  mlflow_experiment: lyapnav-tune-paper
drive:
  name: burger
  run_dir: null
  model_uri: null
  goal: null
  stamped: false
  stale_s: 0.5
  use_sim_time: false
  record: null
  storage: mcap
  replay: null
  replay_atol: 0.0001
  duration_s: null
  topics:
    scan: scan
    odom: odom
    goal: goal_pose
    cmd_vel: cmd_vel
  scan:
    invalid_return: range_max
  limits:
    v_max: 0.22
    w_max: 2.84
ros_world:
  name: default
  backend: batched
  lockstep: true
  stamped: false
  spawn: null
  republish_s: 1.0
  duration_s: null
  frames:
    odom: odom
    base: base_footprint
    scan: base_scan
  topics:
    scan: scan
    odom: odom
    cmd_vel: cmd_vel
    clock: /clock
seed: 0
backend: batched
device: cpu
artifacts_dir: artifacts
reports_dir: reports
experiment_name: paper
resume: false
train:
  episodes: 1000
  env_steps: null
  num_envs: 16
  checkpoint_every: 50
  off_policy_chunk_steps: 64
  torch_threads: 1
  precision: fp32
  progress: true
  overwrite: false
  run_dir: artifacts/runs/paper/ppo-lyapunov/s0
evaluate:
  run_dir: null
  model_uri: null
  out_dir: null
  episodes: 200
  starts:
    origin:
      random_start: false
      seed_offset: 100000
    random:
      random_start: true
      seed_offset: 300000
  backend: pybullet
  engine: env
  ros2_timeout_s: 30.0
  trajectories: 8
  worlds: []
variant:
  stage: train
  jobs: null
  launcher: local
  ray_address: null
adaptive:
  group: 5
  interims: 5
  first_seed: 0
  permutations: 10000
  seed: 0
build_world:
  out_dir: artifacts/world
  figure: reports/figures/world.png
  pose:
  - -0.2
  - -0.1
  - 0.6
  goal:
  - 1.0
  - 1.0
