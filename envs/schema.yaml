# The one declaration of every config leaf the stages read: its type and range. envs/schema.py checks every
# leaf of a composed config against it before a stage writes anything (pipeline.cli.checked, on every
# stage's command line), and
# tests/pipeline/test_schema.py fails on a leaf of any composed config (every experiment x algo, every world,
# shaping and reward) that no line here declares. README's bad-input table of ranges is generated from it
# (python -m envs.schema --table).
#
# A key is a dotted path; `*` stands for any one name (a margin's measure, a reward term, a tuned parameter).
# A spec is one of:
#   int [lo, hi]       an integer (not a bool) within the bounds; ( ) exclude a bound; inf is no bound
#   float [lo, hi]     a finite number (an int too) within the bounds; NaN is never one
#   bool | str | name | path | uri   (a name, path or URI is never the empty string)
#   one of a, b, c     one of these strings (a str whose names are a table in code, the one `choose` reads,
#                      says where in a comment: that table is their declaration)
#   list | list[int] | list[float] | list[str] | list[point]   a list (of that item type; a point is [x, y], two
#                      finite numbers)
#   any                a value another validator reads whole (a nested list or a mapping, or null)
# and may end in `| null` (the key may be null). A resource key's upper bound is what keeps a run inside a
# machine's memory (a beam, an env or an episode costs memory in proportion: see envs/schema.py, estimate).

seed: int [0, 9223372036854775807]
backend: str  # names: envs.BACKENDS
device: str
artifacts_dir: path
reports_dir: path
experiment_name: name
resume: bool

env.name: str
env.control_dt: float (0, 10]
env.max_episode_steps: int [1, 100000]
env.collision_range: float (0, 1]
env.arena.interior: float (0, 100]
env.arena.wall_height: float (0, 10]
env.arena.wall_thickness: float (0, 10]
env.robot.radius: float (0, 1]
env.robot.randomize_spawn: bool
env.robot.spawn: list[float]
env.robot.spawn_clearance: float [0, 10]
env.robot.v_max: float (0, 10]
env.robot.v_min: float [0, 10]
env.robot.w_max: float (0, 100]
env.robot.wheel_radius: float (0, 1]
env.robot.wheel_separation: float (0, 10]
env.lidar.beams: int [1, 4096]
env.lidar.height: float [0, 10]
env.lidar.layout: str  # names: envs/observation.py
env.lidar.mount_offset: float [-1, 1]
env.lidar.noise_std: float [0, 10]
env.lidar.range_max: float (0, 100]
env.lidar.range_min: float [0, 100]
env.observation.obstacle_info: bool
env.obstacles.height: float (0, 10]
env.obstacles.positions: list[point]
env.obstacles.radius: float (0, 10]
env.obstacles.shapes: any
env.goal.exclude_centres: list[point] | null
env.goal.first: list[float]
env.goal.grid.high: float [-100, 100]
env.goal.grid.low: float [-100, 100]
env.goal.grid.step: float (0, 100]
env.goal.marker_size: float [0, 10]
env.goal.min_separation: float [0, 100]
env.goal.obstacle_clearance: float [0, 10] | null
env.goal.on_failure: str  # names: envs/world.py
env.goal.on_reach: str  # names: envs/world.py
env.goal.origin_clearance: float [0, 10] | null
env.goal.points: list[point] | null
env.goal.reach_distance: float (0, 10]
env.layout.randomize: bool
env.layout.stream: str  # names: envs/layout.py STREAMS
env.layout.boxes.count: list[int]
env.layout.boxes.length: list[float]
env.layout.boxes.width: list[float]
env.layout.boxes.yaw: list[float]
env.layout.circles.count: list[int]
env.layout.circles.radius: list[float]
env.layout.clearance: float [0, 10]
env.layout.goal_clearance: float [0, 10]
env.layout.height: float (0, 10]
env.layout.keep_clear: float [0, 10]
env.pybullet.collision: str  # names: envs/pybullet_engine.py
env.pybullet.env_spacing: float (0, 1000]
env.pybullet.mesh_segments: int [3, 4096]
env.reward.name: str
env.reward.terms.*.fn: str
env.reward.terms.*.weight: float [-1000000, 1000000]
env.reward.terms.*.params.decimals: int [0, 15]
env.reward.terms.*.params.scale: float [-1000000, 1000000]
env.reward.terms.*.params.turn_gain: float [-100, 100]

shaping.name: str
shaping.eta: float [0, 1]
shaping.scale: float [-1000000, 1000000]
shaping.distance_index: int [0, 100000]

algo.name: str
algo.declare: any  # a plugin algorithm's own keys and their specs (envs/schema.py, plugin_declarations)
algo.check_for_nan: bool
algo.num_steps_per_env: int [2, 100000]
algo.num_warmup_steps: int [0, 100000000]
algo.updates_per_step: int [1, 1000]
algo.mini_batch_size: int [1, 100000000] | null
algo.obs_groups.*: list[str]
algo.runner.class_name: str
algo.actor.class_name: str
algo.actor.activation: str
algo.actor.last_activation: str | null
algo.actor.hidden_dims: list[int]
algo.actor.obs_normalization: bool
algo.actor.action_high: float [-1000, 1000]
algo.actor.action_low: float [-1000, 1000]
algo.actor.distribution_cfg.class_name: str
algo.actor.distribution_cfg.init_std: float (0, 100]
algo.actor.distribution_cfg.std_type: str  # names: rsl_rl's
algo.critic.class_name: str
algo.critic.activation: str
algo.critic.last_activation: str | null
algo.critic.hidden_dims: list[int]
algo.critic.obs_normalization: bool
algo.algorithm.class_name: str
algo.algorithm.batch_size: int [1, 1000000]
algo.algorithm.betas: list[float]
algo.algorithm.buffer_size: int [1, 100000000]
algo.algorithm.clip_param: float (0, 10]
algo.algorithm.desired_kl: float (0, 10] | null
algo.algorithm.entropy_coef: float [0, 100]
algo.algorithm.gamma: float [0, 1]
algo.algorithm.init_alpha: float (0, 1000]
algo.algorithm.lam: float [0, 1]
algo.algorithm.learning_rate: float (0, inf)  # any positive step: one that diverges is train's NaN stop (exit 3)
algo.algorithm.max_grad_norm: float (0, 1000000]
algo.algorithm.noise.std: float [0, 100]
algo.algorithm.noise.type: str
algo.algorithm.noise_clip: float [0, 100]
algo.algorithm.normalize_advantage_per_mini_batch: bool
algo.algorithm.num_learning_epochs: int [1, 10000]
algo.algorithm.num_mini_batches: int [1, 100000]
algo.algorithm.policy_delay: int [1, 1000]
algo.algorithm.schedule: str  # names: rsl_rl's
algo.algorithm.target_entropy: float [-1000, 1000] | null
algo.algorithm.target_noise: float [0, 100]
algo.algorithm.tau: float (0, 1]
algo.algorithm.use_clipped_value_loss: bool
algo.algorithm.value_loss_coef: float [0, 1000]

train.episodes: int [1, 100000000] | null
train.env_steps: int [1, 100000000000] | null
train.num_envs: int [1, 4096]
train.checkpoint_every: int [1, 100000000]
train.off_policy_chunk_steps: int [1, 100000000]
train.overwrite: bool
train.precision: str  # names: pipeline/precision.py PRECISIONS
train.progress: bool
train.run_dir: path
train.torch_threads: int [1, 1024]

evaluate.backend: str  # names: pipeline/evaluate.py BACKENDS
evaluate.engine: str  # names: pipeline/evaluate.py ENGINES
evaluate.episodes: int [1, 20000]
evaluate.model_uri: uri | null
evaluate.out_dir: path | null
evaluate.ros2_timeout_s: float (0, 86400]
evaluate.run_dir: path | null
evaluate.starts.*.random_start: bool
evaluate.starts.*.seed_offset: int [0, 1000000000000]
evaluate.trajectories: int [0, 10000]
evaluate.worlds: list[str]

build_world.figure: path
build_world.goal: list[float]
build_world.out_dir: path
build_world.pose: list[float]

tracking.experiment: name
tracking.model: str  # names: pipeline/models.py MODES
tracking.uri: uri

report.out_dir: path
report.confidence: float (0, 1)
report.window: int [1, 100000]
report.contrast: any
report.contrast.*: str
report.design.kind: str | null
report.design.commit: str | null
report.design.note: path | null
report.design.why: str | null
report.failing.below: float [-1000000, 1000000]
report.failing.confidence: float (0, 1)
report.failing.content: float (0, 1)
report.matrix.algo: list[str]
report.matrix.shaping: list[str]
report.matrix.seed: list[int]
report.rliable.reps: int [1, 1000000]
report.variant_seeds.*: list[int]
report.rliable.seed: int [0, 9223372036854775807]
report.sources: any
report.verdict.alpha: float (0, 0.5)
report.verdict.margins.*.delta: float (0, 1]
report.verdict.margins.*.why: str
report.verdict.power.grid: list[int]
report.verdict.power.sims: int [10, 1000000]
report.verdict.power.target: float (0, 1)
report.verdict.primary.group: str
report.verdict.primary.measure: str

adaptive.first_seed: int [0, 9223372036854775807]
adaptive.group: int [1, 1000]
adaptive.interims: int [1, 1000]
adaptive.permutations: int [1, 10000000]
adaptive.seed: int [0, 9223372036854775807]

variant.jobs: int [1, 1024] | null
variant.launcher: str  # names: pipeline/variant.py LAUNCHERS
variant.ray_address: str | null
variant.stage: str  # names: pipeline/variant.py STAGES

tune.name: str
tune.n_trials: int [1, 100000]
tune.seed: int [0, 9223372036854775807]
tune.storage: uri
tune.study_name: name
tune.mlflow_experiment: name
tune.out_dir: path
tune.run_dir: path
tune.enqueue: any
tune.budget.episodes: int [1, 100000000]
tune.budget.report_every: int [1, 100000000]
tune.eval.backend: str  # names: pipeline/evaluate.py BACKENDS
tune.eval.episodes: int [1, 20000]
tune.eval.seed: int [0, 9223372036854775807]
tune.heartbeat.grace_s: float (0, 86400]
tune.heartbeat.interval_s: float (0, 86400]
tune.heartbeat.max_retry: int [0, 1000]
tune.objective.return_scale: float (0, 1000000000]
tune.objective.tie_break: float [0, 1]
tune.pruner.name: str
tune.pruner.hyperband.max_resource: int [1, 100000000]
tune.pruner.hyperband.min_resource: int [1, 100000000]
tune.pruner.hyperband.reduction_factor: int [2, 1000]
tune.pruner.median.n_startup_trials: int [0, 100000]
tune.pruner.median.n_warmup_steps: int [0, 100000000]
tune.pruner.threshold.lower: float [-1000000000, 1000000000]
tune.sampler.constant_liar: bool
tune.sampler.n_startup_trials: int [0, 100000]
tune.space.*.key: str
tune.space.*.type: str  # names: pipeline/tune.py
tune.space.*.low: float [-1000000000, 1000000000]
tune.space.*.high: float [-1000000000, 1000000000]

drive.name: str
drive.duration_s: float (0, 100000000] | null
drive.goal: list[float] | null
drive.limits.v_max: float (0, 10]
drive.limits.w_max: float (0, 100]
drive.model_uri: uri | null
drive.record: path | null
drive.replay: path | null
drive.replay_atol: float [0, 1000]
drive.run_dir: path | null
drive.scan.invalid_return: str  # names: envs/scan.py INVALID_RETURN
drive.stale_s: float (0, 3600]
drive.stamped: bool
drive.storage: str  # names: pipeline/drive.py STORAGES
drive.topics.*: str
drive.use_sim_time: bool

ros_world.name: str
ros_world.backend: str  # names: envs.BACKENDS
ros_world.duration_s: float (0, 100000000] | null
ros_world.frames.*: str
ros_world.lockstep: bool
ros_world.republish_s: float (0, 3600]
ros_world.spawn: list[float] | null
ros_world.stamped: bool
ros_world.topics.*: str
