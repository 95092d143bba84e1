"""Bad input, stage by stage: exit status 2, one sentence naming the key, and nothing created or changed.

Each case runs in-process (the stage's CLI path: `pipeline.cli.stage_main` for train, `run_stage` for the
others), in its own tmp_path holding the MLflow store and artifacts, which must be byte for byte as before.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from envs.config import ConfigError
from pipeline import build_world, cli, params, train, tune
from pipeline.cli import run_stage
from pipeline.drive import ALIASES as DRIVE_ALIASES
from pipeline.paths import confine
from pipeline.policy_io import load_policy

ROOT = Path(__file__).resolve().parents[2]
SECRET = "s3cretPW"
PG = f"postgresql://alice:{SECRET}@127.0.0.1:1/db"


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under root with its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}


def composed(tmp: Path, *overrides: str):
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[
            "experiment=smoke", "train.progress=false", f"artifacts_dir={tmp / 'artifacts'}",
            f"reports_dir={tmp / 'reports'}", f"tracking.uri=sqlite:///{tmp / 'mlflow.db'}",
            f"tune.storage=sqlite:///{tmp / 'optuna.db'}", f"build_world.out_dir={tmp / 'artifacts' / 'world'}",
            f"build_world.figure={tmp / 'reports' / 'world.png'}", *overrides,
        ])


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished DDPG smoke run (its own store): copied into the cases that need a previous run."""
    tmp = tmp_path_factory.mktemp("finished")
    train.run(composed(tmp, "algo=ddpg"))
    return tmp


def _copy_finished(finished: Path, tmp: Path) -> Path:
    """The finished run and its store as if trained in `tmp` (its run.json bound to the run dir there)."""
    for name in ("artifacts", "mlflow.db"):
        src = finished / name
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, tmp / name)
    out = next((tmp / "artifacts" / "runs").rglob("run.json")).parent
    marker = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**marker, "run_dir": str(out)}) + "\n")
    return out


def copied_to_seed_5(finished, tmp):
    """`cp -a .../s0 .../s5` (issue 35, item 3): s5 holds s0's run.json, checkpoint and MLflow run id."""
    out = _copy_finished(finished, tmp)
    shutil.copytree(out, out.parent / "s5", symlinks=True)
    return ["algo=ddpg", "seed=5"]


def old_checkpoint(finished, tmp):
    """A checkpoint without its run's config, as lyapnav wrote before resume compared configs."""
    out = _copy_finished(finished, tmp)
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    del state["config"]
    torch.save(state, out / "checkpoint.pt")
    return ["algo=ddpg"]


# --- setups: prepare tmp_path (before the snapshot) and return extra overrides ------------------------------

def finished_run(finished, tmp):
    _copy_finished(finished, tmp)
    return ["algo=ddpg"]


def run_json_seed_text(finished, tmp):
    """The finished run's run.json with its seed as text: off its declaration (envs/files.yaml), so not known ours."""
    out = _copy_finished(finished, tmp)
    doc = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**doc, "seed": str(doc["seed"])}) + "\n")
    return ["algo=ddpg"]


def truncated_checkpoint(finished, tmp):
    out = _copy_finished(finished, tmp)
    data = (out / "checkpoint.pt").read_bytes()
    (out / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    return ["algo=ddpg"]


class Marker:
    """A pickled object that would create a file when unpickled (torch.load(weights_only=False) runs it)."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def pickled_checkpoint(finished, tmp):
    out = _copy_finished(finished, tmp)
    torch.save({"trainer": Marker(str(tmp / "pwned")), "rows": []}, out / "checkpoint.pt")
    return ["algo=ddpg"]


def foreign_folder(finished, tmp):
    out = tmp / "artifacts" / "runs" / "smoke" / "ppo-lyapunov" / "s0"
    out.mkdir(parents=True)
    (out / "precious.txt").write_text("not a run\n")
    return []


def text_file_as_store(finished, tmp):
    (tmp / "notes.db").write_text("not a database\n")
    return [f"tracking.uri=sqlite:///{tmp / 'notes.db'}"]


def damaged_store(tmp: Path) -> list[str]:
    """mlflow.db with SQLite's header and a garbage body (issue 22, item 8)."""
    import sqlite3

    if not (tmp / "mlflow.db").exists():
        con = sqlite3.connect(tmp / "mlflow.db")
        con.execute("CREATE TABLE alembic_version (version_num TEXT)")
        con.commit()
        con.close()
    data = (tmp / "mlflow.db").read_bytes()
    (tmp / "mlflow.db").write_bytes(data[:100] + bytes(range(256)) * ((len(data) - 100) // 256 + 1))
    return []


def damaged_store_train(finished, tmp):
    return damaged_store(tmp)


def foreign_sqlite(tmp: Path, name: str = "mlflow.db") -> list[str]:
    """Another program's SQLite database where a store is named (issue 35, Stores)."""
    import sqlite3

    with sqlite3.connect(tmp / name) as con:
        con.execute("CREATE TABLE notes (body TEXT)")
    return []


def foreign_sqlite_train(finished, tmp):
    return foreign_sqlite(tmp)


_HELD: list = []  # connections that hold a store locked until the test process ends


def locked_store(finished, tmp):
    """A whole MLflow store that another connection holds exclusively locked (issue 35, Stores): it is not
    damaged, and the sentence says so."""
    import sqlite3

    shutil.copy2(finished / "mlflow.db", tmp / "mlflow.db")
    con = sqlite3.connect(tmp / "mlflow.db", isolation_level=None)
    con.execute("BEGIN EXCLUSIVE")
    _HELD.append(con)
    return []


def file_as_artifacts_dir(finished, tmp):
    (tmp / "afile").write_text("a file where a folder should be\n")
    return [f"artifacts_dir={tmp / 'afile' / 'artifacts'}"]


def broken_yaml(finished, tmp):
    shutil.copytree(ROOT / "conf", tmp / "conf")
    (tmp / "conf" / "shaping" / "lyapunov.yaml").write_text("name: lyapunov\neta: [0.4\n")
    return ["-cp", str(tmp / "conf")]


def none(finished, tmp):
    return []


TRAIN = [
    # (id, setup, overrides, the key the sentence names)
    ("unknown-algo", none, ["algo=nope"], "algo = 'nope'"),
    ("unknown-shaping", none, ["shaping=foo"], "shaping = 'foo'"),
    ("unknown-env", none, ["env=mars"], "env = 'mars'"),
    ("unknown-key", none, ["nokey=3"], "nokey"),
    ("yaml-syntax-error", broken_yaml, [], "lyapunov.yaml"),
    ("device-tpu", none, ["device=tpu"], "device = 'tpu'"),
    ("seed-abc", none, ["seed=abc"], "seed = 'abc'"),
    ("seed-float", none, ["seed=1.5"], "seed = 1.5"),
    ("backend", none, ["backend=cuda_magic"], "backend = 'cuda_magic'"),
    ("class-name", none, ["algo.algorithm.class_name=foo:Bar"], "algo.algorithm.class_name = 'foo:Bar'"),
    ("runner-class-name", none, ["algo.runner.class_name=foo:Bar"], "algo.runner.class_name = 'foo:Bar'"),
    ("updates-per-step-0", none, ["algo=td3", "algo.updates_per_step=0"], "algo.updates_per_step = 0"),
    ("warmup-negative", none, ["algo=sac", "algo.num_warmup_steps=-1"], "algo.num_warmup_steps = -1"),
    ("eta-abc", none, ["shaping.eta=abc"], "shaping.eta = 'abc'"),
    ("eta-above-1", none, ["shaping.eta=1.5"], "shaping.eta"),
    ("eta-below-0", none, ["shaping.eta=-0.1"], "shaping.eta"),
    ("episodes-true", none, ["train.episodes=true"], "train.episodes = True"),
    ("episodes-0", none, ["train.episodes=0"], "train.episodes = 0"),
    ("episodes-negative", none, ["train.episodes=-5"], "train.episodes = -5"),
    ("no-budget", none, ["train.episodes=null"], "train.episodes"),
    ("num-envs-0", none, ["train.num_envs=0"], "train.num_envs = 0"),
    ("checkpoint-every-abc", none, ["train.checkpoint_every=abc"], "train.checkpoint_every = 'abc'"),
    ("torch-threads-0", none, ["train.torch_threads=0"], "train.torch_threads = 0"),
    ("precision-fp16", none, ["train.precision=fp16"], "train.precision = 'fp16'"),
    ("run-dir-leaves-artifacts", none, ["train.run_dir=../../etc/x"], "train.run_dir = '../../etc/x'"),
    ("run-dir-absolute-elsewhere", none, ["train.run_dir=/tmp/lyapnav-elsewhere"], "train.run_dir"),
    ("artifacts-dir-under-a-file", file_as_artifacts_dir, [], "train.run_dir"),
    ("tracking-no-server", none, ["tracking.uri=http://127.0.0.1:9/"], "tracking.uri = 'http://127.0.0.1:9/'"),
    ("tracking-no-folder", none, ["tracking.uri=sqlite:////no/such/folder/m.db"], "tracking.uri"),
    ("tracking-file-store", none, ["tracking.uri=./mlruns"], "tracking.uri = './mlruns'"),
    ("tracking-not-a-database", text_file_as_store, [], "tracking.uri"),
    ("tracking-password", none, [f"tracking.uri={PG}"], "tracking.uri = 'postgresql://***@"),
    # a raw @ in the password: the userinfo ends at the URI's last @, so the sentence names host and port whole
    ("tracking-password-with-at", none, [f"tracking.uri=postgresql://alice:{SECRET}@x@127.0.0.1:1/db"],
     "tracking.uri = 'postgresql://***@127.0.0.1:1/db'"),
    ("tracking-model-mode", none, ["tracking.model=pickle"], "tracking.model = 'pickle'"),
    ("foreign-folder", foreign_folder, [], "train.run_dir"),
    ("our-run-without-resume", finished_run, [], "train.run_dir"),
    ("truncated-checkpoint", truncated_checkpoint, ["resume=true"], "resume = True"),
    ("run-json-off-its-declaration-resume", run_json_seed_text, ["resume=true"], "train.run_dir"),
    ("run-json-off-its-declaration-overwrite", run_json_seed_text, ["train.overwrite=true"], "train.run_dir"),
    ("pickled-checkpoint", pickled_checkpoint, ["resume=true"], "resume = True"),
    # issue 35, items 2 and 3: resume continues the run it was, in its own folder, or nothing
    ("resume-precision-changed", finished_run, ["resume=true", "train.precision=bf16"], "train.precision = 'bf16'"),
    ("resume-eta-changed", finished_run, ["resume=true", "shaping.eta=0.3"], "shaping.eta = 0.3"),
    ("resume-max-episode-steps-changed", finished_run, ["resume=true", "env.max_episode_steps=41"],
     "env.max_episode_steps = 41"),
    ("resume-lidar-layout-changed", finished_run, ["resume=true", "env.lidar.layout=gazebo"],
     "env.lidar.layout = 'gazebo'"),
    ("resume-budget-shrunk", finished_run, ["resume=true", "train.episodes=8"], "train.episodes = 8"),
    ("resume-budget-kind-changed", finished_run, ["resume=true", "train.episodes=null", "train.env_steps=900"],
     "train.env_steps = 900"),
    ("resume-copied-run-dir", copied_to_seed_5, ["resume=true"], "resume = True"),
    # the fingerprint compares every key but the few declared to change: a sample of the rest
    ("resume-gamma-changed", finished_run, ["resume=true", "algo.algorithm.gamma=0.95"], "algo.algorithm.gamma = 0.95"),
    # (another shaping is another run dir: named here, the finished run's own)
    ("resume-shaping-changed", finished_run, ["resume=true", "shaping=none",
                                              "train.run_dir=${artifacts_dir}/runs/smoke/ddpg-lyapunov/s0"],
     "resume=true continues a run only with the config it was trained with"),
    ("resume-env-changed", finished_run, ["resume=true", "env=turtlebot3_stage1"],
     "resume=true continues a run only with the config it was trained with"),
    ("resume-checkpoint-without-config", old_checkpoint, ["resume=true"], "resume = True"),
    # issue 22, item 7: each of these wrote a run and then raised, raised a traceback, or was accepted
    ("potential-scale-nan", none, ["shaping=potential", "shaping.scale=nan"], "shaping.scale"),
    ("v-max-0", none, ["env.robot.v_max=0"], "env.robot.v_max = 0"),
    ("num-mini-batches-0", none, ["algo.algorithm.num_mini_batches=0"], "algo.algorithm.num_mini_batches = 0"),
    ("learning-rate-nan", none, ["algo.algorithm.learning_rate=nan"], "algo.algorithm.learning_rate = nan"),
    ("seed-2-to-the-64", none, ["seed=18446744073709551616"], "seed = 18446744073709551616"),
    ("seed-negative", none, ["seed=-1"], "seed = -1"),
    ("num-steps-per-env-1", none, ["algo.num_steps_per_env=1"], "algo.num_steps_per_env = 1"),
    ("ddpg-batch-size-0", none, ["algo=ddpg", "algo.algorithm.batch_size=0"], "algo.algorithm.batch_size = 0"),
    ("ddpg-noise-foo", none, ["algo=ddpg", "algo.algorithm.noise.type=foo"], "algo.algorithm.noise.type = 'foo'"),
    ("num-envs-ten-million", none, ["train.num_envs=10000000"], "train.num_envs = 10000000"),
    ("gamma-above-1", none, ["algo.algorithm.gamma=1.0001"], "algo.algorithm.gamma = 1.0001"),
    ("ddpg-tau-2", none, ["algo=ddpg", "algo.algorithm.tau=2"], "algo.algorithm.tau = 2"),
    ("obstacle-radius-negative", none, ["env.obstacles.radius=-0.15"], "env.obstacles.radius = -0.15"),
    ("run-dir-is-artifacts-root", none, ["train.overwrite=true", "train.run_dir=${artifacts_dir}"], "train.run_dir"),
    ("lambda-above-1", none, ["algo.algorithm.lam=1.5"], "algo.algorithm.lam = 1.5"),
    ("clip-param-0", none, ["algo.algorithm.clip_param=0"], "algo.algorithm.clip_param = 0"),
    ("epochs-0", none, ["algo.algorithm.num_learning_epochs=0"], "algo.algorithm.num_learning_epochs = 0"),
    ("learning-rate-0", none, ["algo.algorithm.learning_rate=0"], "algo.algorithm.learning_rate = 0"),
    ("learning-rate-inf", none, ["algo.algorithm.learning_rate=inf"], "algo.algorithm.learning_rate = inf"),
    ("ddpg-buffer-size-0", none, ["algo=ddpg", "algo.algorithm.buffer_size=0"], "algo.algorithm.buffer_size = 0"),
    ("ddpg-gamma-negative", none, ["algo=ddpg", "algo.algorithm.gamma=-0.1"], "algo.algorithm.gamma = -0.1"),
    ("sac-tau-0", none, ["algo=sac", "algo.algorithm.tau=0"], "algo.algorithm.tau = 0"),
    ("td3-learning-rate-nan", none, ["algo=td3", "algo.algorithm.learning_rate=nan"], "algo.algorithm.learning_rate"),
    ("eta-nan", none, ["shaping.eta=nan"], "shaping.eta"),
    ("potential-scale-inf", none, ["shaping=potential", "shaping.scale=inf"], "shaping.scale"),
    ("potential-distance-index-negative", none, ["shaping=potential", "shaping.distance_index=-1"],
     "shaping.distance_index"),
    ("v-min-above-v-max", none, ["env.robot.v_min=0.5"], "env.robot.v_min = 0.5"),
    ("w-max-0", none, ["env.robot.w_max=0"], "env.robot.w_max = 0"),
    ("obstacle-height-0", none, ["env.obstacles.height=0"], "env.obstacles.height = 0"),
    ("seed-true", none, ["seed=true"], "seed = True"),
    ("num-envs-true", none, ["train.num_envs=true"], "train.num_envs = True"),
    ("tracking-damaged-store", damaged_store_train, [], "tracking.uri"),
    # issue 35, Stores
    ("tracking-foreign-sqlite", foreign_sqlite_train, [], "tracking.uri"),
    # locked is not damaged: the sentence says which (wait or retry), not "restore it from a backup"
    ("tracking-locked-store", locked_store, [], "is locked by another process"),
    ("lyapunov-value-without-critic-hook", none, ["algo.algorithm.class_name=rsl_rl.algorithms:PPO",
                                                  "shaping=lyapunov_value"], "shaping.name = 'lyapunov_value'"),
    # issue 35, one schema (envs/schema.yaml): silent nonsense and unbounded resources, refused by their declaration
    ("collision-range-0", none, ["env.collision_range=0"], "env.collision_range = 0"),
    ("collision-range-100", none, ["env.collision_range=100"], "env.collision_range = 100"),
    ("robot-radius-negative", none, ["env.robot.radius=-0.1"], "env.robot.radius = -0.1"),
    ("reach-distance-negative", none, ["env.goal.reach_distance=-0.2"], "env.goal.reach_distance = -0.2"),
    ("mount-offset-nan", none, ["env.lidar.mount_offset=nan"], "env.lidar.mount_offset = nan"),
    ("lidar-height-nan", none, ["env.lidar.height=nan"], "env.lidar.height = nan"),
    ("margin-delta-5", none, ["report.verdict.margins.success_rate.delta=5"],
     "report.verdict.margins.success_rate.delta = 5"),
    ("beams-a-million", none, ["env.lidar.beams=1000000"], "env.lidar.beams = 1000000"),
    ("mesh-segments-1e8", none, ["env.pybullet.mesh_segments=100000000"], "env.pybullet.mesh_segments = 100000000"),
    ("num-envs-65536", none, ["train.num_envs=65536"], "train.num_envs = 65536"),
    ("evaluate-episodes-100000", none, ["evaluate.episodes=100000"], "evaluate.episodes = 100000"),
    ("replay-buffer-past-memory", none, ["algo=ddpg", "algo.algorithm.buffer_size=100000000", "env.lidar.beams=4096"],
     "algo.algorithm.buffer_size = 100000000"),
    ("undeclared-key", none, ["+train.speed=9"], "train.speed = 9"),
    # issue 35, the trial's rows that had no test: a traceback after writing mlflow.db, YAML's .nan read as text
    ("tracking-experiment-empty", none, ["tracking.experiment=''"], "tracking.experiment = ''"),
    ("goal-points-yaml-nan", none, ["env.goal.points=[[.nan,0.0]]"], "env.goal.points = [['.nan', 0.0]]"),
    ("goal-points-one-number", none, ["env.goal.points=[[1.0]]"], "env.goal.points = [[1.0]]"),
    ("reward-weight-nan", none, ["env.reward.terms.progress.weight=nan"], "env.reward.terms.progress.weight = nan"),
    ("reward-weight-inf", none, ["env.reward.terms.progress.weight=inf"], "env.reward.terms.progress.weight = inf"),
    ("beams-a-hundred-thousand", none, ["env.lidar.beams=100000"], "env.lidar.beams = 100000"),
    ("range-max-nan", none, ["env.lidar.range_max=nan"], "env.lidar.range_max = nan"),
]


def _one_sentence(err: str, key: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    line = lines[0]
    assert key in line and line.endswith("."), line
    assert SECRET not in err, line
    return line


@pytest.mark.parametrize("case, setup, overrides, key", TRAIN, ids=[c[0] for c in TRAIN])
def test_train_bad_input(finished, tmp_path, monkeypatch, capsys, case, setup, overrides, key):
    extra = setup(finished, tmp_path)
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    # hydra/job_logging=none: Hydra would bind a logging handler to the captured stdout of this test
    monkeypatch.setattr(sys, "argv", [train.__file__, "hydra/job_logging=none", "hydra/hydra_logging=none",
                                      "experiment=smoke", "train.progress=false",
                                      f"artifacts_dir={tmp_path / 'artifacts'}",
                                      f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}", *overrides, *extra])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        cli.stage_main(train.run)
    assert exit_.value.code == 2
    _one_sentence(capsys.readouterr().err, key)
    assert snapshot(tmp_path) == before
    assert not (tmp_path / "pwned").exists()  # the pickled checkpoint was never unpickled


# --- the other stages, through run_stage (their CLI's code path) --------------------------------------------

def _stage_exit(capsys, run: Callable, cfg) -> tuple[int, str]:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        # as the stage's command line calls it (cli.stage_main): the schema first; params' own config is no stage's
        run_stage(run if run is params.run else (lambda c: run(cli.checked(c))), cfg)
    return exit_.value.code, capsys.readouterr().err


def params_cfg(tmp: Path, overrides: list[str], check: bool = False):
    return OmegaConf.create({"check": check, "token": None, "path": str(tmp / "params.yaml"),
                             "overrides": overrides})


def stale_params(tmp: Path):
    params.write(tmp / "params.yaml", ["experiment=smoke"])
    text = (tmp / "params.yaml").read_text().replace("episodes: 12", "episodes: 5", 1)
    (tmp / "params.yaml").write_text(text)


def evaluate_inputs(cfg):
    """What pipeline.evaluate must check (wired there by its owner): out_dir confinement and the policy file."""
    run_dir = Path(cfg.evaluate.run_dir or cfg.train.run_dir)
    confine(cfg, "evaluate.out_dir", cfg.evaluate.out_dir or Path(cfg.artifacts_dir) / "eval")
    load_policy(run_dir / "policy.pt")
    return {}


def truncated_policy(tmp: Path):
    out = tmp / "artifacts" / "run"
    out.mkdir(parents=True)
    (out / "policy.pt").write_bytes(b"PK\x03\x04 truncated")
    return [f"evaluate.run_dir={out}"]


def finished_store(tmp: Path):
    """An MLflow store with a registered model (lyapnav-ppo-none), as a finished smoke train leaves it."""
    from pipeline import train

    train.run(composed(tmp, "algo=ppo", "shaping=none"))
    return []


def trained_then_damaged_store(tmp: Path):
    """A finished smoke run (the default algo and shaping), then its store damaged: evaluate must not write."""
    from pipeline import train

    train.run(composed(tmp))
    return damaged_store(tmp)


def _variant_run(cfg):
    from pipeline import variant

    return variant.run(cfg)


def evaluated_runs(tmp: Path, change: Callable[[dict], None]) -> list[str]:
    """The smoke matrix trained and evaluated (tests/pipeline/test_report.py's hand-made runs), then `change` applied
    to every start mode of every eval.json."""
    import json

    from tests.pipeline.test_report import fake_runs

    fake_runs(composed(tmp))
    for path in (tmp / "artifacts" / "eval").rglob("eval.json"):
        doc = json.loads(path.read_text())
        for entry in doc["starts"].values():
            change(entry)
        path.write_text(json.dumps(doc))
    return []


def eval_without_counts(tmp: Path) -> list[str]:
    """eval.json as lyapnav wrote it before it stored counts: float32 rates and a float episode count."""
    def old(entry: dict) -> None:
        for k in ("successes", "collisions", "timeouts"):
            del entry[k]
        entry["episodes"] = float(entry["episodes"])
    return evaluated_runs(tmp, old)


def eval_counts_not_summing(tmp: Path) -> list[str]:
    return evaluated_runs(tmp, lambda entry: entry.update(timeouts=entry["timeouts"] + 1))


CONFIRMATORY = ["report.design.kind=confirmatory", "report.design.commit=4a82455",
                "report.design.note=reports/confirm_ddpg/DESIGN.md"]


def _first_cell(tmp: Path):
    """The smoke matrix's hand-made runs (as evaluated_runs), and its first cell."""
    from tests.pipeline.test_report import fake_runs

    from pipeline.cells import cells

    cfg = composed(tmp)
    fake_runs(cfg)
    return cells(cfg)[0]


def run_cut_at_a_row(tmp: Path) -> list[str]:
    """episodes.csv cut at a row boundary: a whole file of a run short of its budget (issue 35, item 4)."""
    path = _first_cell(tmp).run_dir / "episodes.csv"
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:3]))
    return []


def run_json_disagrees(tmp: Path) -> list[str]:
    """A run.json within its declaration whose finished run counts other episodes than episodes.csv holds."""
    cell = _first_cell(tmp)
    (cell.run_dir / "run.json").write_text(json.dumps({"run_id": "x", "run_dir": str(cell.run_dir), "seed": cell.seed,
                                                        "tracking_uri": "sqlite:///mlflow.db",
                                                        "finished": {"episodes": 9, "env_steps": 90}}) + "\n")
    return []


def run_json_off_its_declaration(tmp: Path) -> list[str]:
    """run.json whose finished episode count is text (envs/files.yaml declares an integer)."""
    cell = _first_cell(tmp)
    (cell.run_dir / "run.json").write_text(json.dumps({"run_id": "x", "run_dir": str(cell.run_dir), "seed": cell.seed,
                                                        "tracking_uri": "sqlite:///mlflow.db",
                                                        "finished": {"episodes": "12", "env_steps": 90}}) + "\n")
    return []


def episodes_csv_off_its_declaration(tmp: Path) -> list[str]:
    """episodes.csv whose first row's collision is 2 (a flag: 0 or 1)."""
    path = _first_cell(tmp).run_dir / "episodes.csv"
    lines = path.read_text().splitlines(keepends=True)
    fields = lines[1].rstrip("\n").split(",")
    fields[5] = "2"
    path.write_text("".join([lines[0], ",".join(fields) + "\n", *lines[2:]]))
    return []


def evaluated(tmp: Path) -> list[str]:
    """The smoke matrix trained and evaluated, whole: a refusal is then the key's, not the missing runs'."""
    return evaluated_runs(tmp, lambda entry: None)


def eval_json_an_array(tmp: Path) -> list[str]:
    (_first_cell(tmp).eval_dir / "eval.json").write_text("[1, 2]\n")
    return []


def eval_rate_as_text(tmp: Path) -> list[str]:
    path = _first_cell(tmp).eval_dir / "eval.json"
    doc = json.loads(path.read_text())
    entry = next(iter(doc["starts"].values()))
    entry["success_rate"] = str(entry["success_rate"])
    path.write_text(json.dumps(doc))
    return []


def episodes_csv_of_random_bytes(tmp: Path) -> list[str]:
    (_first_cell(tmp).run_dir / "episodes.csv").write_bytes(bytes(range(256)) * 4)
    return []


def episodes_csv_header_only(tmp: Path) -> list[str]:
    path = _first_cell(tmp).run_dir / "episodes.csv"
    path.write_text(path.read_text().splitlines(keepends=True)[0])
    return []


def another_variants_eval_dir(tmp: Path) -> list[str]:
    """The first cell's evaluate.out_dir holding the second variant's evaluation (issue 35: the report read it as
    the first's): copied over, as `evaluate.out_dir=<another variant's eval dir>` would have written it."""
    from tests.pipeline.test_report import fake_runs

    from pipeline.cells import cells

    cfg = composed(tmp)
    fake_runs(cfg)
    first, *rest = cells(cfg)
    other = next(c for c in rest if c.variant != first.variant)
    shutil.copy2(other.eval_dir / "eval.json", first.eval_dir / "eval.json")
    return []


def evaluated_in_another_world(tmp: Path) -> list[str]:
    path = _first_cell(tmp).eval_dir / "eval.json"
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "world": "turtlebot3_stage3"}))
    return []


def _report_run(cfg):
    from pipeline import report

    return report.run(cfg)


def _evaluate_run(cfg):
    from pipeline import evaluate

    return evaluate.run(cfg)


def _drive_run(cfg):
    from pipeline import drive

    return drive.run(cfg)


def _ros_world_run(cfg):
    from pipeline import ros_world

    return ros_world.run(cfg)


def existing_folder(tmp: Path):
    (tmp / "bag").mkdir()
    return [f"drive.record={tmp / 'bag'}"]


def shipped_policy(tmp: Path):
    """tests/ros/data's trained policy as this config's train run (policy.pt and policy.onnx)."""
    out = tmp / "artifacts" / "runs" / "smoke" / "ppo-lyapunov" / "s0"
    out.mkdir(parents=True)
    for f in ("policy.pt", "policy.onnx"):
        shutil.copy(ROOT / "tests" / "ros" / "data" / f, out / f)
    return []


def run_json_of(text: str) -> Callable[[Path], list[str]]:
    """The shipped policy's run dir with `text` as its run.json (issue 35: evaluate read it past a damage); {run_dir}
    in it is the run dir."""
    def setup(tmp: Path) -> list[str]:
        shipped_policy(tmp)
        out = tmp / "artifacts" / "runs" / "smoke" / "ppo-lyapunov" / "s0"
        (out / "run.json").write_text(text.replace("{run_dir}", str(out)))
        return []
    return setup


ROS = [
    # pipeline.drive, pipeline.ros_world and evaluate.engine=ros2 (issue 32): refused before any node starts
    ("drive-stale-s-0", _drive_run, None, ["drive.stale_s=0"], "drive.stale_s = 0"),
    ("drive-goal-one-number", _drive_run, None, ["drive.goal=[1.0]"], "drive.goal = [1.0]"),
    ("drive-invalid-return-zero", _drive_run, None, ["drive.scan.invalid_return=zero"],
     "drive.scan.invalid_return = 'zero'"),
    ("drive-storage-bag", _drive_run, None, ["drive.storage=bag"], "drive.storage = 'bag'"),
    ("drive-v-max-0", _drive_run, None, ["drive.limits.v_max=0"], "drive.limits.v_max = 0"),
    ("drive-stamped-maybe", _drive_run, None, ["drive.stamped=maybe"], "drive.stamped = 'maybe'"),
    ("drive-use-sim-time-1", _drive_run, None, ["drive.use_sim_time=1"], "drive.use_sim_time = 1"),
    ("drive-duration-negative", _drive_run, None, ["drive.duration_s=-1"], "drive.duration_s = -1"),
    ("drive-replay-atol-negative", _drive_run, None, ["drive.replay_atol=-1"], "drive.replay_atol = -1"),
    ("drive-topic-empty", _drive_run, None, ["drive.topics.scan=''"], "drive.topics.scan = ''"),
    ("drive-record-exists", _drive_run, existing_folder, [], "drive.record"),
    ("drive-replay-missing", _drive_run, None, ["drive.replay=/no/such/bag"], "drive.replay = '/no/such/bag'"),
    # python -m pipeline.drive replay=<bag>: the command line's short key, written out as its __main__ does
    ("drive-replay-alias-missing", _drive_run, None, cli.expand_aliases(["replay=/no/such/bag"], DRIVE_ALIASES),
     "drive.replay = '/no/such/bag'"),
    ("drive-no-policy", _drive_run, None, [], "drive.run_dir"),
    ("drive-model-no-store", _drive_run, None, ["drive.model_uri=models:/lyapnav-ppo-none/latest"],
     "drive.model_uri = 'models:/lyapnav-ppo-none/latest'"),
    ("ros-world-backend-gpu", _ros_world_run, None, ["ros_world.backend=gpu"], "ros_world.backend = 'gpu'"),
    ("ros-world-lockstep-maybe", _ros_world_run, None, ["ros_world.lockstep=maybe"], "ros_world.lockstep = 'maybe'"),
    ("ros-world-spawn-two", _ros_world_run, None, ["ros_world.spawn=[1.0,2.0]"], "ros_world.spawn = [1.0, 2.0]"),
    ("ros-world-republish-0", _ros_world_run, None, ["ros_world.republish_s=0"], "ros_world.republish_s = 0"),
    ("ros-world-duration-0", _ros_world_run, None, ["ros_world.duration_s=0"], "ros_world.duration_s = 0"),
    ("ros-world-random-layouts", _ros_world_run, None, ["env.layout.randomize=true"], "env.layout.randomize"),
    ("evaluate-engine-unknown", _evaluate_run, shipped_policy, ["evaluate.engine=ros3"], "evaluate.engine = 'ros3'"),
    ("evaluate-ros2-with-worlds", _evaluate_run, shipped_policy, ["evaluate.engine=ros2",
                                                                  "evaluate.worlds=[turtlebot3_stage1]"],
     "evaluate.worlds = ['turtlebot3_stage1']"),
    ("evaluate-ros2-timeout-0", _evaluate_run, shipped_policy, ["evaluate.engine=ros2", "evaluate.ros2_timeout_s=0"],
     "evaluate.ros2_timeout_s = 0"),
    ("evaluate-ros2-random-layouts", _evaluate_run, shipped_policy, ["evaluate.engine=ros2",
                                                                     "env.layout.randomize=true"], "evaluate.engine"),
]


OTHERS = [
    # (id, stage run, setup(tmp) -> overrides, overrides, key)
    ("params-value-override", "params", None, ["train.episodes=5"], "overrides = 'train.episodes=5'"),
    ("params-unknown-experiment", "params", None, ["experiment=nope"], "experiment = 'nope'"),
    ("params-unknown-group", "params", None, ["algo=nope"], "algo = 'nope'"),
    ("params-check-stale", "params-check", stale_params, [], "params.yaml key train.episodes = 5"),
    ("params-check-missing", "params-check", None, [], "params.yaml"),
    ("build-world-beams-0", build_world.run, None, ["env.lidar.beams=0"], "env.lidar.beams"),
    ("build-world-obstacle-outside", build_world.run, None, ["env.obstacles.positions=[[2.0,0.0]]"],
     "env.obstacles.positions[0]"),
    ("evaluate-no-policy", evaluate_inputs, None, [], "evaluate.run_dir"),
    ("evaluate-truncated-policy", evaluate_inputs, truncated_policy, [], "evaluate.run_dir"),
    ("evaluate-out-dir-leaves-artifacts", evaluate_inputs, None, ["evaluate.out_dir=/etc/lyapnav"],
     "evaluate.out_dir = '/etc/lyapnav'"),
    ("evaluate-no-run", _evaluate_run, None, [], "evaluate.run_dir"),
    # no store there yet: refused before MLflow would create one
    ("evaluate-model-no-store", _evaluate_run, None, ["evaluate.model_uri=models:/lyapnav-ppo-none/latest"],
     "evaluate.model_uri = 'models:/lyapnav-ppo-none/latest'"),
    ("evaluate-model-unknown", _evaluate_run, finished_store, ["evaluate.model_uri=models:/lyapnav-nope/3"],
     "evaluate.model_uri = 'models:/lyapnav-nope/3'"),
    ("report-no-runs", _report_run, None, [], "report.matrix"),
    ("report-matrix-unknown-shaping", _report_run, None, ["report.matrix.shaping=[lyapunovv]"],
     "report.matrix.shaping = 'lyapunovv'"),
    ("report-out-dir-leaves-reports", _report_run, None, ["report.out_dir=/etc/lyapnav"],
     "report.out_dir = '/etc/lyapnav'"),
    ("variant-unknown-stage", _variant_run, None, ["variant.stage=report"], "variant.stage = 'report'"),
    ("variant-jobs-0", _variant_run, None, ["variant.jobs=0"], "variant.jobs = 0"),
    ("variant-unknown-launcher", _variant_run, None, ["variant.launcher=slurm"], "variant.launcher = 'slurm'"),
    ("tune-n-trials-0", tune.run, None, ["tune.n_trials=0"], "tune.n_trials = 0"),
    ("tune-inverted-range", tune.run, None, ["tune.space.eta.low=0.9", "tune.space.eta.high=0.1"],
     "tune.space.eta.low"),
    ("tune-unknown-pruner", tune.run, None, ["tune.pruner.name=foo"], "tune.pruner.name = 'foo'"),
    ("tune-space-key-missing", tune.run, None, ["shaping=none"], "tune.space.eta.key"),
    ("tune-storage-password", tune.run, None, [f"tune.storage={PG}"], "tune.storage = 'postgresql://***@"),
    ("tune-tracking-password", tune.run, None, [f"tracking.uri={PG}"], "tracking.uri = 'postgresql://***@"),
    ("tune-run-dir-leaves-artifacts", tune.run, None, ["tune.run_dir=/tmp/lyapnav-trials"], "tune.run_dir"),
    ("tune-out-dir-leaves-reports", tune.run, None, ["tune.out_dir=/etc/lyapnav"], "tune.out_dir"),
    ("tune-eta-abc", tune.run, None, ["tune.enqueue=[{eta: abc}]"], "tune.enqueue[0].eta"),
    # issue 22, item 7
    ("tune-eval-seed-abc", tune.run, None, ["tune.eval.seed=abc"], "tune.eval.seed = 'abc'"),
    ("tune-grace-inf", tune.run, None, ["tune.heartbeat.grace_s=inf"], "tune.heartbeat.grace_s = inf"),
    ("tune-return-scale-abc", tune.run, None, ["tune.objective.return_scale=abc"],
     "tune.objective.return_scale = 'abc'"),
    ("tune-tie-break-abc", tune.run, None, ["tune.objective.tie_break=abc"], "tune.objective.tie_break = 'abc'"),
    ("tune-max-retry-true", tune.run, None, ["tune.heartbeat.max_retry=true"], "tune.heartbeat.max_retry = True"),
    ("report-window-true", _report_run, None, ["report.window=true"], "report.window = True"),
    ("report-rliable-seed-true", _report_run, None, ["report.rliable.seed=true"], "report.rliable.seed = True"),
    # issue 33: seeds that fail
    ("report-failing-below-abc", _report_run, None, ["report.failing.below=abc"], "report.failing.below = 'abc'"),
    ("report-failing-content-1", _report_run, None, ["report.failing.content=1"], "report.failing.content = 1"),
    ("report-failing-confidence-0", _report_run, None, ["report.failing.confidence=0"],
     "report.failing.confidence = 0"),
    # issue 33: what kind of study a report is (pipeline/report/design.py)
    ("report-design-kind-sure", _report_run, None, ["report.design.kind=sure"], "report.design.kind = 'sure'"),
    ("report-design-exploratory-without-why", _report_run, None, ["report.design.kind=exploratory"],
     "report.design.why = None"),
    ("report-design-commit-not-in-history", _report_run, None, [*CONFIRMATORY, "report.design.commit=deadbee"],
     "report.design.commit = 'deadbee'"),
    ("report-design-commit-uppercase", _report_run, None, [*CONFIRMATORY, "report.design.commit=4A82455"],
     "report.design.commit = '4A82455'"),
    ("report-design-note-not-in-commit", _report_run, None, [*CONFIRMATORY, "report.design.note=reports/NOPE.md"],
     "report.design.note = 'reports/NOPE.md'"),
    ("build-world-radius-negative", build_world.run, None, ["env.obstacles.radius=-0.15"], "env.obstacles.radius"),
    ("build-world-v-max-nan", build_world.run, None, ["env.robot.v_max=nan"], "env.robot.v_max = nan"),
    ("evaluate-damaged-store", _evaluate_run, trained_then_damaged_store, [], "tracking.uri"),
    # issue 35: a damaged run.json, refused before evaluate writes a file (an unknown run id was, after 11)
    ("evaluate-run-json-not-json", _evaluate_run, run_json_of("{not json"), [], "evaluate.run_dir"),
    ("evaluate-run-json-a-list", _evaluate_run, run_json_of("[1, 2]"), [], "evaluate.run_dir"),
    ("evaluate-run-json-unknown-run", _evaluate_run, run_json_of('{"run_id": "0123456789abcdef", "run_dir": '
                                                                 '"{run_dir}", "seed": 0, "tracking_uri": "x"}'), [],
     "evaluate.run_dir"),
    # issue 35: run.json held against its declaration (envs/files.yaml) before a field is read
    ("evaluate-run-json-seed-text", _evaluate_run, run_json_of('{"run_id": "0123456789abcdef", "run_dir": '
                                                               '"{run_dir}", "seed": "0", "tracking_uri": "x"}'), [],
     "evaluate.run_dir"),
    ("report-damaged-store", _report_run, damaged_store, [], "tracking.uri"),
    # issue 35: the resource bounds hold in every stage (evaluate crashed on these after train refused them)
    ("evaluate-episodes-100000", _evaluate_run, None, ["evaluate.episodes=100000"], "evaluate.episodes = 100000"),
    ("evaluate-mesh-segments-1e8", _evaluate_run, None, ["env.pybullet.mesh_segments=100000000"],
     "env.pybullet.mesh_segments = 100000000"),
    ("tune-storage-foreign-sqlite", tune.run, lambda tmp: foreign_sqlite(tmp, "optuna.db"), [], "tune.storage"),
    # issue 33: eval.json's outcome counts (pipeline/outcomes.py)
    ("report-eval-without-counts", _report_run, eval_without_counts, [], "evaluate.out_dir"),
    ("report-eval-counts-not-summing", _report_run, eval_counts_not_summing, [], "evaluate.out_dir"),
    # issue 35, item 4: a report refuses incomplete evidence, naming the cell
    ("report-run-cut-at-a-row", _report_run, run_cut_at_a_row, [], "train.run_dir"),
    ("report-run-json-disagrees", _report_run, run_json_disagrees, [], "train.run_dir"),
    ("report-run-json-off-its-declaration", _report_run, run_json_off_its_declaration, [], "train.run_dir"),
    ("report-episodes-csv-off-its-declaration", _report_run, episodes_csv_off_its_declaration, [], "train.run_dir"),
    ("report-evaluated-in-another-world", _report_run, evaluated_in_another_world, [], "evaluate.out_dir"),
    # issue 35, the trial's report tracebacks, and an evaluation of another variant read as this one's
    ("report-eval-json-an-array", _report_run, eval_json_an_array, [], "evaluate.out_dir"),
    ("report-eval-rate-as-text", _report_run, eval_rate_as_text, [], "evaluate.out_dir"),
    ("report-episodes-csv-random-bytes", _report_run, episodes_csv_of_random_bytes, [], "train.run_dir"),
    ("report-episodes-csv-header-only", _report_run, episodes_csv_header_only, [], "train.run_dir"),
    ("report-primary-null", _report_run, evaluated, ["report.verdict.primary=null"], "report.verdict.primary"),
    ("report-primary-group-train", _report_run, evaluated, ["report.verdict.primary.group=train"],
     "report.verdict.primary"),
    ("report-primary-margin-deleted", _report_run, evaluated, ["~report.verdict.margins.success_rate"],
     "report.verdict.margins"),
    ("report-another-variants-eval-dir", _report_run, another_variants_eval_dir, [], "evaluate.out_dir"),
    *ROS,
]


@pytest.mark.parametrize("case, stage, setup, overrides, key", OTHERS, ids=[c[0] for c in OTHERS])
def test_other_stages_bad_input(tmp_path, monkeypatch, capsys, case, stage, setup, overrides, key):
    extra = setup(tmp_path) if setup else []
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    if stage in ("params", "params-check"):
        code, err = _stage_exit(capsys, params.run, params_cfg(tmp_path, overrides, stage == "params-check"))
    else:
        code, err = _stage_exit(capsys, stage, composed(tmp_path, *overrides, *extra))
    assert code == 2
    _one_sentence(err, key)
    assert snapshot(tmp_path) == before


def test_policy_io_loads_a_real_policy(finished):
    policy = load_policy(next((finished / "artifacts").rglob("policy.pt")))
    assert tuple(policy(torch.zeros(3, 26)).shape) == (3, 2)


def test_the_table_has_100_cases():
    assert len(TRAIN) + len(OTHERS) >= 100


def test_hydra_errors_are_one_sentence_from_the_command_line(tmp_path):
    """The real CLI (one subprocess): an unknown group is one line and exit 2, not Hydra's report."""
    from tests.conftest import stage_cli

    proc = stage_cli("pipeline.train", tmp_path, "algo=nope", timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if not line.startswith("pybullet build time")]
    assert lines == ["error: algo = 'nope' is invalid: must be one of ddpg, ppo, sac, td3."]
    assert sorted(tmp_path.iterdir()) == []



@pytest.mark.parametrize("flags", [["-m", "--cfg", "job"], ["--info", "-m"]])
def test_hydras_own_flag_conflicts_are_one_sentence(tmp_path, monkeypatch, capsys, flags):
    """Issue 35: `-m --cfg job` was Hydra's ValueError traceback ("Only one of --run, --multirun, --cfg, ...")."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [train.__file__, *flags, "experiment=smoke", f"tracking.uri={PG}"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        cli.stage_main(train.run)
    assert exit_.value.code == 2
    named = " ".join(f for f in flags if f.startswith("-"))
    line = _one_sentence(capsys.readouterr().err, f"the command line's flags {named!r} are invalid")
    assert "Only one of --run, --multirun, --cfg" in line
    assert sorted(tmp_path.iterdir()) == []


def test_a_stages_own_value_error_keeps_its_traceback(monkeypatch):
    """Only Hydra's own ValueError is a command-line sentence: a stage's is its bug, raised as it is."""
    def run(cfg):
        raise ValueError("a stage's bug")

    monkeypatch.setattr(sys, "argv", [train.__file__, "experiment=smoke", "hydra/job_logging=none",
                                      "hydra/hydra_logging=none", "hydra.run.dir=."])
    with pytest.raises(ValueError, match="a stage's bug"):
        cli.hydra_main(lambda: run(None))


def test_a_store_is_told_locked_damaged_or_foreign(tmp_path, monkeypatch):
    """Issue 35, Stores: "locked" (wait or retry) is not "damaged" (restore it), and a database with tables but not
    the store's is refused before the store writes its own into it; an MLflow store is not an Optuna one."""
    import sqlite3

    from pipeline import tracking

    monkeypatch.setattr(tracking, "LOCK_WAIT_S", 0.1)
    db = tmp_path / "m.db"
    with sqlite3.connect(db) as con:
        for table in ("experiments (x TEXT)", "runs (x TEXT)", "alembic_version (version_num TEXT)"):
            con.execute(f"CREATE TABLE {table}")
    tracking.check_sqlite_schema(db, "tracking.uri", "sqlite:///m.db")  # an MLflow store: accepted
    with pytest.raises(ConfigError, match=r"is MLflow's store, not an Optuna store, which would write its tables"):
        tracking.check_sqlite_schema(db, "tune.storage", "sqlite:///m.db", "Optuna")
    held = sqlite3.connect(db, isolation_level=None)
    held.execute("BEGIN EXCLUSIVE")
    with pytest.raises(ConfigError) as err:
        tracking.check_sqlite_schema(db, "tracking.uri", "sqlite:///m.db")
    held.close()
    assert "is locked by another process (still after 0.1 s); wait for it to finish, or retry." in str(err.value)
    assert "damaged" not in str(err.value)
    foreign_sqlite(tmp_path, "notes.db")
    with pytest.raises(ConfigError, match=r"is another program's SQLite database \(tables notes\), not an MLflow"):
        tracking.check_sqlite_schema(tmp_path / "notes.db", "tracking.uri", "sqlite:///notes.db")
    damaged_store(tmp_path)  # mlflow.db, a garbage body
    with pytest.raises(ConfigError, match="is a damaged SQLite database"):
        tracking.check_sqlite_schema(tmp_path / "mlflow.db", "tracking.uri", "sqlite:///mlflow.db")


def test_build_world_is_one_writer(tmp_path, monkeypatch, capsys):
    """Issue 35 (Low): two build_worlds into one folder raced (one removed the other's world between its rmtree and
    its move); the second now waits for nothing and is refused in one sentence, writing nothing."""
    from pipeline.lock import one_writer

    monkeypatch.chdir(tmp_path)
    cfg = composed(tmp_path)
    parent = Path(cfg.build_world.out_dir).parent
    with one_writer(parent, "another build_world", note_pid=False):
        before = snapshot(tmp_path)
        code, err = _stage_exit(capsys, build_world.run, cfg)
        assert code == 2 and snapshot(tmp_path) == before
    assert _one_sentence(err, "build_world.out_dir").startswith(f"error: build_world.out_dir = '{parent}' is invalid")
    assert not (parent / "world").exists()
