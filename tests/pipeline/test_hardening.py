"""Hardening (issue 10): nothing lost or doubled on a kill, no orphaned run, no folder deleted that is not ours,
no credential written anywhere, and a policy.onnx that loads from the MLflow store."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from envs.config import ConfigError
from pipeline import train, tune
from pipeline.cli import run_stage
from pipeline.tracking import Tracker
from pipeline.uri import redacted
from tests.pipeline.test_bad_input import composed

ROOT = Path(__file__).resolve().parents[2]
SECRET = "s3cretPW"
PG = f"postgresql://alice:{SECRET}@127.0.0.1:1/db"
EPISODE_KEYS = list(train.EPISODE_METRICS)


def store(tmp: Path) -> MlflowClient:
    return MlflowClient(tracking_uri=f"sqlite:///{tmp / 'mlflow.db'}")


def all_runs(tmp: Path, experiment: str = "lyapnav-smoke"):
    client = store(tmp)
    exp = client.get_experiment_by_name(experiment)
    return [] if exp is None else client.search_runs([exp.experiment_id])


def episodes_csv(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "episodes.csv") as fh:
        return list(csv.DictReader(fh))


def strip_wall_time(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


def assert_each_episode_once(tmp: Path, run_dir: Path, n: int) -> None:
    """Exactly one FINISHED run, and one value per episode per metric, equal to episodes.csv."""
    found = all_runs(tmp)
    assert len(found) == 1 and found[0].info.status == "FINISHED", [(r.info.run_id, r.info.status) for r in found]
    rows = episodes_csv(run_dir)
    assert len(rows) == n
    client = store(tmp)
    for key in EPISODE_KEYS:
        history = client.get_metric_history(found[0].info.run_id, key)
        assert sorted(m.step for m in history) == list(range(n)), key  # no gap, no duplicate
    returns = {m.step: m.value for m in client.get_metric_history(found[0].info.run_id, "train/episode_return")}
    assert [returns[i] for i in range(n)] == pytest.approx([float(r["return"]) for r in rows])


# --- item 4 + 5: a seeded schedule of SIGKILLs over one smoke run -------------------------------------------

def test_sigkill_at_20_seeded_moments_loses_and_doubles_nothing(tmp_path):
    # one epoch of two mini-batches per rollout: the run is about its kills and checkpoints, not its updates
    overrides = ["experiment=smoke", "algo=ppo", "train.progress=false", "train.episodes=300",
                 "train.checkpoint_every=2", "algo.algorithm.num_learning_epochs=1", "algo.algorithm.num_mini_batches=2",
                 f"artifacts_dir={tmp_path / 'artifacts'}", f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}"]
    cmd = [sys.executable, "-m", "pipeline.train", *overrides]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    rng = random.Random(10)
    kills = 0

    def checkpoint_mtime() -> int:
        # the run's checkpoint.pt (0 before the first): its folder and files come and go while a process runs
        try:
            return max((p.stat().st_mtime_ns for p in (tmp_path / "artifacts").rglob("checkpoint.pt")), default=0)
        except OSError:
            return 0

    for attempt in range(20):
        # every 4th kill lands in start-up and restore (the first: before any checkpoint, an orphaned run);
        # the others land in training, at a random time after this process's first checkpoint
        early = attempt % 4 == 0
        delay = rng.uniform(2.5, 6.0) if early else rng.uniform(0.0, 0.8)
        proc = subprocess.Popen(cmd + (["resume=true"] if attempt else []), cwd=tmp_path, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if not early:
            seen, deadline = checkpoint_mtime(), time.time() + 60
            while proc.poll() is None and time.time() < deadline and checkpoint_mtime() in (seen, 0):
                time.sleep(0.02)
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        _, err = proc.communicate()
        assert proc.returncode in (0, -signal.SIGKILL), (attempt, err.decode()[-2000:])
    final = subprocess.run(cmd + ["resume=true"], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=300)
    assert final.returncode == 0, final.stderr[-2000:]
    assert kills >= 16, kills  # a few may land after a run had already finished
    run_dir = Path(json.loads(final.stdout.strip().splitlines()[-1])["run_dir"])
    assert_each_episode_once(tmp_path, run_dir, 300)
    # and exact: the same episodes as the run never killed (issue 22, item 4)
    whole = tmp_path / "whole"
    whole.mkdir()
    unkilled = train.run(composed(whole, *[o for o in overrides[1:] if not o.startswith(("artifacts_dir=",
                                                                                          "tracking.uri="))]))
    assert strip_wall_time(episodes_csv(run_dir)) == strip_wall_time(episodes_csv(Path(unkilled["run_dir"])))


def test_a_store_whose_writer_was_killed_mid_transaction_passes_the_check_and_is_rolled_back(tmp_path):
    # the kill schedule met it: a SIGKILL inside an MLflow write leaves a hot journal; the store is whole once
    # rolled back, which a read-only check could not do ("attempt to write a readonly database": refused as damaged)
    import sqlite3

    from pipeline.tracking import check_sqlite_schema

    db = tmp_path / "mlflow.db"
    con = sqlite3.connect(db)
    con.executescript("CREATE TABLE alembic_version (version_num TEXT); INSERT INTO alembic_version VALUES ('x');"
                      "CREATE TABLE t (v BLOB);")
    con.commit()
    con.close()
    pid = os.fork()
    if pid == 0:  # a writer that dies inside its transaction (pages spilled to the file, original ones journalled)
        child = sqlite3.connect(db, isolation_level=None)
        child.execute("PRAGMA cache_size=1")
        child.execute("BEGIN")
        for _ in range(200):
            child.execute("INSERT INTO t VALUES (?)", (os.urandom(4000),))
        os._exit(0)
    os.waitpid(pid, 0)
    assert (tmp_path / "mlflow.db-journal").exists()
    check_sqlite_schema(db, "tracking.uri", f"sqlite:///{db}")
    assert not (tmp_path / "mlflow.db-journal").exists()
    con = sqlite3.connect(db)
    assert con.execute("SELECT count(*) FROM t").fetchone() == (0,)  # the uncommitted rows are gone
    con.close()


def test_a_kill_before_the_first_checkpoint_is_continued_in_the_same_run(tmp_path, monkeypatch):
    class Killed(BaseException):
        pass

    def die(self, tracker, t0):  # as a SIGKILL: no checkpoint, no finish, the run stays RUNNING
        raise Killed

    monkeypatch.setattr(train.Session, "_checkpoint", die)
    monkeypatch.setattr(Tracker, "finish", lambda self, status="FINISHED": None)
    with pytest.raises(Killed):
        train.run(composed(tmp_path, "algo=ddpg"))
    monkeypatch.undo()
    (orphan,) = all_runs(tmp_path)
    assert orphan.info.status == "RUNNING"
    result = train.run(composed(tmp_path, "algo=ddpg", "resume=true"))
    assert result["run_id"] == orphan.info.run_id
    assert_each_episode_once(tmp_path, Path(result["run_dir"]), 12)


def test_a_kill_between_run_json_and_the_run_id_is_adopted_by_its_tag(tmp_path, monkeypatch):
    class Killed(BaseException):
        pass

    real_start = Tracker.start

    def start_then_die(self, *args, **kwargs):
        real_start(self, *args, **kwargs)
        raise Killed  # the MLflow run exists, run.json still says run_id null

    monkeypatch.setattr(Tracker, "start", start_then_die)
    monkeypatch.setattr(Tracker, "finish", lambda self, status="FINISHED": None)
    with pytest.raises(Killed):
        train.run(composed(tmp_path, "algo=ddpg"))
    monkeypatch.undo()
    run_dir = next((tmp_path / "artifacts").rglob("run.json")).parent
    assert json.loads((run_dir / "run.json").read_text())["run_id"] is None
    result = train.run(composed(tmp_path, "algo=ddpg", "resume=true"))
    assert_each_episode_once(tmp_path, Path(result["run_dir"]), 12)


# --- item 2: no folder deleted that is not ours ---------------------------------------------------------------

def test_overwrite_replaces_our_run_and_only_ours(tmp_path):
    first = train.run(composed(tmp_path, "algo=ddpg"))
    run_dir = Path(first["run_dir"])
    with pytest.raises(ConfigError, match="resume=true or replace it with train.overwrite=true"):
        train.run(composed(tmp_path, "algo=ddpg"))
    (run_dir / "notes.txt").write_text("mine")  # a user's file in our run dir: overwrite deletes only ours
    second = train.run(composed(tmp_path, "algo=ddpg", "train.overwrite=true"))
    assert second["run_id"] != first["run_id"] and len(episodes_csv(run_dir)) == 12
    assert (run_dir / "notes.txt").read_text() == "mine"
    (run_dir / "run.json").unlink()  # no longer ours: even overwrite leaves it alone
    with pytest.raises(ConfigError, match="no train run created"):
        train.run(composed(tmp_path, "algo=ddpg", "train.overwrite=true"))
    assert (run_dir / "policy.pt").exists()


def test_resuming_with_another_learning_rate_is_refused(tmp_path):
    # issue 35: a resume continues the run it was, or nothing (before, it applied the new rate and warned: the run was
    # then neither run, and its MLflow params, fixed at the start, named the old rate)
    train.run(composed(tmp_path, "algo=ddpg"))
    with pytest.raises(ConfigError, match=r"^algo.algorithm.learning_rate = 1e-05 is invalid: .* was trained with "
                       r"algo.algorithm.learning_rate = 0.0003.* or set train.overwrite=true to start anew.$"):
        train.plan(composed(tmp_path, "algo=ddpg", "resume=true", "algo.algorithm.learning_rate=1e-5"))


# --- item 6 and 7: credentials masked everywhere; policy.onnx loads from MLflow ------------------------------

@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """A PPO and a DDPG smoke run and a 1-trial study, each with a password planted in a URI of its config."""
    tmp = tmp_path_factory.mktemp("planted")
    out = {}
    import io
    from contextlib import redirect_stderr, redirect_stdout

    buf_out, buf_err = io.StringIO(), io.StringIO()
    with redirect_stdout(buf_out), redirect_stderr(buf_err):
        for algo in ("ppo", "ddpg"):
            out[algo] = run_stage(train.run, composed(tmp, f"algo={algo}", f"tune.storage={PG}", f"+note={PG}"))
        out["tune"] = run_stage(tune.run, composed(tmp, "algo=ddpg", "tune.n_trials=1", "tune.enqueue=[]",
                                                   f"+note={PG}", "tune.budget.episodes=4",
                                                   "tune.budget.report_every=4", "tune.eval.episodes=4"))
        for uri_key in ("tracking.uri", "tune.storage"):
            try:
                run_stage(tune.run, composed(tmp, "algo=ddpg", f"{uri_key}={PG}"))
            except SystemExit:
                pass
    return tmp, out, buf_out.getvalue() + buf_err.getvalue()


@pytest.mark.parametrize("uri, shown", [
    # issue 22, item 2: a password as a query parameter, in any quoting, and passwords with quotes, spaces and "@"
    (f"postgresql://127.0.0.1:55432/optuna?user=alice&password={SECRET}",
     "postgresql://127.0.0.1:55432/optuna?user=***&password=***"),
    (f"postgresql://127.0.0.1/db?sslmode=require&PWD={SECRET}&x=1", "postgresql://127.0.0.1/db?sslmode=require&PWD=***&x=***"),
    (f"postgresql://h/db?token={SECRET}#frag", "postgresql://h/db?token=***#***"),
    (f"mysql://u:it's {SECRET}@h:3306/db", "mysql://***@h:3306/db"),
    (f'redis://u:"{SECRET} @x"@[::1]:6379/0', "redis://***@[::1]:6379/0"),
])
def test_query_secrets_and_odd_passwords_are_redacted(uri, shown):
    assert redacted(uri) == shown


def test_hydra_prints_no_password_for_cfg_job(tmp_path):
    """--cfg job prints the config Hydra holds: the URI's rendering (pipeline.cli.hide_uris); a -m sweep is
    tests/pipeline/test_uri.py's."""
    uri = f"tracking.uri='postgresql://127.0.0.1:1/db?user=alice&password={SECRET}'"
    proc = subprocess.run([sys.executable, "-m", "pipeline.train", "--cfg", "job", "experiment=smoke", uri],
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr  # --cfg job printed the config
    assert SECRET not in proc.stdout + proc.stderr and "password=***" in proc.stdout, proc.stderr
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and SECRET.encode() in p.read_bytes()]


def test_no_password_in_any_output_file_stdout_stderr_or_mlflow(planted):
    tmp, _, printed = planted
    assert "postgresql://***@127.0.0.1:1/db" in printed  # the failing stores were named by their rendering
    assert SECRET not in printed
    for path in tmp.rglob("*"):
        if path.is_file():
            assert SECRET.encode() not in path.read_bytes(), path
    client = store(tmp)
    for exp in client.search_experiments():
        for run in client.search_runs([exp.experiment_id]):
            values = [*run.data.params.values(), *run.data.tags.values()]
            assert not [v for v in values if SECRET in v], run.info.run_name
            for art in client.list_artifacts(run.info.run_id):
                if not art.is_dir:
                    local = client.download_artifacts(run.info.run_id, art.path, str(tmp / "dl"))
                    assert SECRET.encode() not in Path(local).read_bytes()
    # a train run's params are what defines it; the whole config, masked, is its config.yaml artifact
    ppo = next(r for r in all_runs(tmp) if r.data.tags["algo"] == "ppo")
    assert "tune.storage" not in ppo.data.params
    config = Path(client.download_artifacts(ppo.info.run_id, "config.yaml", str(tmp / "dl-config")))
    assert "postgresql://***@127.0.0.1:1/db" in config.read_text()


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_logged_policy_onnx_is_self_contained_and_matches_policy_pt(planted, algo, tmp_path):
    import onnxruntime as ort

    tmp, out, _ = planted
    run_id = out[algo]["run_id"]
    client = store(tmp)
    names = {a.path for a in client.list_artifacts(run_id)}
    assert "policy.onnx" in names and not any(n.endswith(".data") for n in names)
    onnx_path = client.download_artifacts(run_id, "policy.onnx", str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx"]
    session = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    obs = torch.randn(64, 26, generator=torch.Generator().manual_seed(0))
    (got,) = session.run(None, {"obs": obs.numpy()})
    want = torch.jit.load(str(Path(out[algo]["run_dir"]) / "policy.pt"))(obs).detach().numpy()
    assert got.shape == (64, 2)
    np.testing.assert_allclose(got, want, atol=1e-5)
    # the checkpoint beside it holds plain data only: it loads with weights_only=True
    state = torch.load(Path(out[algo]["run_dir"]) / "checkpoint.pt", weights_only=True)
    assert set(train.CHECKPOINT_KEYS) <= set(state)


# --- issue 22, item 4: a resumed run is the run that was never stopped -----------------------------------------

@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_a_run_stopped_after_a_checkpoint_resumes_bit_for_bit(tmp_path, algo):
    def cfg(where: Path, *extra: str):
        where.mkdir(exist_ok=True)
        return composed(where, f"algo={algo}", "train.episodes=16", "train.checkpoint_every=4", "tracking.model=none",
                        *extra)

    whole = train.run(cfg(tmp_path / "whole"))

    def stop(episodes, policy, tracker):
        if episodes >= 8:
            raise KeyboardInterrupt  # as a kill right after the checkpoint (the run is KILLED)

    with pytest.raises(KeyboardInterrupt):
        train.run(cfg(tmp_path / "cut"), on_checkpoint=stop)
    # and as a SIGKILL in the ONNX export leaves it (issue 35, Low): the staging folder goes with the resume
    left = next((tmp_path / "cut" / "artifacts").rglob("run.json")).parent / ".staging-killed"
    left.mkdir()
    resumed = train.run(cfg(tmp_path / "cut", "resume=true"))
    assert not left.exists()
    # every episode, every column but the wall clock, and the final weights: as if never stopped
    assert strip_wall_time(episodes_csv(Path(resumed["run_dir"]))) == strip_wall_time(episodes_csv(Path(whole["run_dir"])))
    assert resumed["env_steps"] == whole["env_steps"]
    weights = [train.load_checkpoint(Path(r["run_dir"]) / "checkpoint.pt")["trainer"]["alg"] for r in (whole, resumed)]
    assert all(torch.equal(a, b) for a, b in zip(weights[0]["actor_state_dict"].values(),
                                                 weights[1]["actor_state_dict"].values(), strict=True))


# --- issue 22, items 3 and 9: one writer per run dir; overwrite never deletes a root ----------------------------

def test_a_second_writer_is_refused_naming_the_holders_pid_and_changes_nothing(tmp_path, capsys):
    from pipeline import evaluate
    from pipeline.lock import one_writer

    cfg = composed(tmp_path, "algo=ppo")
    run_dir = Path(cfg.train.run_dir)
    with one_writer(run_dir, "train.run_dir"):  # as another process holds it (flock: per open file)
        with pytest.raises(SystemExit) as exit_info:
            run_stage(train.run, cfg)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and f"pid {os.getpid()}" in err and "train.run_dir" in err, err
        assert [p.name for p in run_dir.iterdir()] == [".lock"] and not all_runs(tmp_path)
    result = train.run(cfg)  # released: the run goes ahead, and its lock file is left empty
    assert (run_dir / ".lock").read_text() == "" and len(episodes_csv(run_dir)) == 12
    out = evaluate.eval_dir(cfg, run_dir)
    with one_writer(out, "evaluate.out_dir"):
        with pytest.raises(ConfigError, match=rf"^evaluate.out_dir = .* another process \(pid {os.getpid()}\)"):
            evaluate.run(cfg)
    assert result["run_id"] and not (out / "eval.json").exists()


def test_a_killed_writers_pid_is_never_named_and_its_lock_died_with_it(tmp_path):
    """Issue 35 (Low): a SIGKILLed writer leaves its pid in .lock (nothing runs to empty it). Its flock died with it,
    so the next writer goes ahead and empties the file; a holder's sentence names a pid only while that process
    lives (README: the flock on the folder is the lock, never the file)."""
    import fcntl

    from pipeline.lock import _holder, one_writer

    folder = tmp_path / "s0"
    code = ("import sys; from pathlib import Path; from pipeline.lock import one_writer\n"
            "with one_writer(Path(sys.argv[1]), 'train.run_dir'):\n    print('held', flush=True); input()\n")
    writer = subprocess.Popen([sys.executable, "-c", code, str(folder)], cwd=ROOT, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    assert writer.stdout.readline().strip() == "held"
    assert (folder / ".lock").read_text().strip() == str(writer.pid)
    assert _holder(folder) == f"another process (pid {writer.pid}) is writing it"
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    assert (folder / ".lock").read_text().strip() == str(writer.pid)  # the dead writer's pid stays in the file
    assert "pid" not in _holder(folder)  # but it is never named: that process is gone
    fd = os.open(folder, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # its lock died with it: free at once
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)
    with one_writer(folder, "train.run_dir"):
        assert (folder / ".lock").read_text().strip() == str(os.getpid())
    assert (folder / ".lock").read_text() == ""


def test_a_failed_writer_leaves_no_folder_it_created(tmp_path):
    from pipeline.lock import one_writer

    with pytest.raises(RuntimeError):
        with one_writer(tmp_path / "new" / "s0", "train.run_dir"):
            raise RuntimeError("failed before its first file")
    assert not (tmp_path / "new" / "s0").exists()


def test_overwrite_with_run_dir_at_the_artifacts_root_is_refused(tmp_path):
    first = train.run(composed(tmp_path, "algo=ddpg"))
    before = sorted(p.relative_to(tmp_path) for p in (tmp_path / "artifacts").rglob("*"))
    with pytest.raises(ConfigError, match="train.run_dir = .* is invalid: must be a folder inside artifacts_dir, not "
                       "artifacts_dir itself"):
        train.run(composed(tmp_path, "algo=ddpg", "train.overwrite=true", f"train.run_dir={tmp_path / 'artifacts'}"))
    assert sorted(p.relative_to(tmp_path) for p in (tmp_path / "artifacts").rglob("*")) == before
    assert Path(first["run_dir"], "policy.pt").exists()


def test_nan_actions_in_evaluation_are_one_sentence_exit_3_and_nothing_written(tmp_path, capsys):
    from pipeline import evaluate

    class NaNPolicy(torch.nn.Module):
        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return torch.full((obs.shape[0], 2), float("nan"))

    cfg = composed(tmp_path, "algo=ddpg", "tracking.model=none")
    run_dir = Path(train.run(cfg)["run_dir"])
    torch.jit.script(NaNPolicy()).save(str(run_dir / "policy.pt"))  # a diverged policy, as a model could be
    out = evaluate.eval_dir(cfg, run_dir)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        run_stage(evaluate.run, cfg)
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 3 and err.startswith("error: ") and "\n" not in err and "NaN" in err, err
    assert not out.exists()


def test_a_run_resumed_after_its_model_was_registered_keeps_one_version(tmp_path):
    # what a kill right after "Created version 1" leaves: the final checkpoint and the version; resume=true then
    # writes the outputs again, and must find that version rather than add a second
    cfg = composed(tmp_path, "algo=ddpg")
    first = train.run(cfg)
    again = train.run(composed(tmp_path, "algo=ddpg", "resume=true"))
    assert first["model_version"] == again["model_version"] == "1" and again["run_id"] == first["run_id"]
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    versions = MlflowClient(tracking_uri=uri, registry_uri=uri).search_model_versions(
        f"name = 'lyapnav-ddpg-{cfg.shaping.name}'")
    assert [str(v.version) for v in versions] == ["1"]
