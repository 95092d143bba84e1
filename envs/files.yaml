# The one declaration of every file a stage reads back: each field's type and range, in schema.yaml's grammar
# (see its header). envs/schema.py's check_file (a JSON object) and check_row (a CSV row, its strings read as the
# declared types) hold a file against it before a stage reads a value from it, so a damaged, hand-edited or
# foreign file is one sentence naming the file, the field, its value and what is allowed, never a traceback or a
# wrong number downstream.
#
# A field no line declares is refused (another writer's file); a missing field is refused unless it may be null;
# a mapping is required unless every field below it may be null (run.json's `finished`). `*` stands for any one
# name (an eval.json start mode). Rules across fields (counts that sum to the episodes, a budget that matches the
# config, a run bound to its run dir) stay with the reader that knows them (pipeline/outcomes.py, report.inputs,
# pipeline/resume.py). world.json is written for other tools (build_world) and read back by no stage, so it is not
# declared here.

# pipeline.evaluate's output, read by the report (and verdict_power): one entry per start mode
eval.json:
  run_dir: path | null         # the train run evaluated, or
  model_uri: str | null        # the registry model evaluated (one of the two)
  algo: str
  shaping: str
  seed: int [0, 9223372036854775807]
  backend: str                # names: pipeline/evaluate.py BACKENDS
  engine: str                 # names: pipeline/evaluate.py ENGINES
  world: str
  starts.*.episode_seed: int [0, inf)
  starts.*.random_start: bool
  starts.*.world: str
  starts.*.pybullet_collision: str | null
  starts.*.successes: int [0, inf)
  starts.*.collisions: int [0, inf)
  starts.*.timeouts: int [0, inf)
  starts.*.episodes: int [1, inf)
  starts.*.success_rate: float [0, 1]
  starts.*.collision_rate: float [0, 1]
  starts.*.timeout_rate: float [0, 1]
  starts.*.spl: float [0, 1] | null
  starts.*.time_to_goal_s: float [0, inf) | null
  starts.*.return_mean: float | null
  starts.*.return_min: float | null
  starts.*.return_max: float | null

# pipeline.train's mark of a run dir it created (pipeline.resume.binding), read by train (resume, overwrite),
# evaluate (its MLflow run) and the report (a finished run's episodes)
run.json:
  run_id: str | null           # null: killed before its MLflow run was made
  run_dir: path
  seed: int [0, 9223372036854775807]
  tracking_uri: str            # redacted (pipeline.uri): never the real one
  finished.episodes: int [0, inf) | null
  finished.env_steps: int [0, inf) | null
  machine.cpu: str | null      # the machine that last wrote it (envs/machine.py); null: written before it was kept
  machine.isa: str | null      # the vector ISA torch dispatches its kernels for
  machine.blas: str | null
  machine.torch: str | null

# pipeline.recorder's rows, one per finished training episode, read by the report (the reward curves)
episodes.csv:
  episode: int [0, inf)
  env_steps: int [0, inf)
  return: float
  length: int [1, inf)
  goals: int [0, inf)
  collision: int [0, 1]
  wall_time: float [0, inf)

# the report's per-seed values (report.tables), read back by recount and verdict_power: a shaping report's rows name
# algo, shaping and experiment, a contrast's its arm
seeds.csv:
  variant: str
  algo: str | null
  shaping: str | null
  experiment: str | null
  seed: int [0, 9223372036854775807]
  group: str
  measure: str
  value: float
  arm: str | null
