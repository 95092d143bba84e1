"""PostgreSQL stores: an Optuna study (tune.storage) and an MLflow server (--backend-store-uri postgresql://...).

A real PostgreSQL (Debian's `postgresql` package; .ci/run installs it) is started on 127.0.0.1 in a temp
dir with initdb/pg_ctl, with password logins; the driver is the `postgres` extra (psycopg 3).
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

from envs.config import ConfigError
from pipeline import train, tune
from pipeline.cli import run_stage
from pipeline.tracking import check_uri
from pipeline.uri import redacted
from tests.pipeline.test_bad_input import composed

USER, SECRET = "alice", "s3cretPW"


def _bin(name: str) -> str:
    found = shutil.which(name) or next(iter(sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))), None)
    assert found, f"{name} not found: install PostgreSQL (apt-get install postgresql; .ci/run does)"
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_server_user(cmd: list[str]) -> list[str]:
    # PostgreSQL refuses to run as root: run it as the postgres user the package creates
    return ["runuser", "-u", "postgres", "--", *cmd] if os.geteuid() == 0 else cmd


@pytest.fixture(scope="module")
def postgres():
    """postgresql://alice:<password>@127.0.0.1:<port>/ with databases optuna and mlflow."""
    # in /tmp itself: pytest's own temp root is private to this user, and the server runs as postgres
    base = Path(tempfile.mkdtemp(prefix="lyapnav-pg-"))
    data, pwfile = base / "data", base / "pw"
    pwfile.write_text(SECRET + "\n")
    if os.geteuid() == 0:
        uid = pwd.getpwnam("postgres").pw_uid
        for p in (base, pwfile):
            os.chown(p, uid, -1)
    subprocess.run(_as_server_user([_bin("initdb"), "-D", str(data), "-U", USER, f"--pwfile={pwfile}",
                                    "--auth=scram-sha-256"]), check=True, capture_output=True)
    port = _free_port()
    subprocess.run(_as_server_user([_bin("pg_ctl"), "-D", str(data), "-l", str(base / "log"), "-w", "-o",
                                    f"-p {port} -k {base} -c listen_addresses=127.0.0.1", "start"]),
                   check=True, capture_output=True)
    import psycopg

    root = f"postgresql://{USER}:{SECRET}@127.0.0.1:{port}"
    with psycopg.connect(f"{root}/postgres", autocommit=True) as con:
        for db in ("optuna", "mlflow"):
            con.execute(f"CREATE DATABASE {db}")
    yield root
    subprocess.run(_as_server_user([_bin("pg_ctl"), "-D", str(data), "-m", "immediate", "stop"]),
                   capture_output=True)
    shutil.rmtree(base, ignore_errors=True)  # the folder this fixture created


def test_a_tune_study_on_postgresql(postgres, tmp_path, capsys):
    url = f"{postgres}/optuna"
    result = run_stage(tune.run, composed(tmp_path, "algo=ddpg", f"tune.storage={url}", "tune.n_trials=2",
                                          "tune.budget.episodes=4", "tune.budget.report_every=4",
                                          "tune.eval.episodes=4"))
    assert result["trials"]["complete"] + result["trials"]["pruned"] == 2
    import optuna

    study = optuna.load_study(study_name=result["study"], storage=url)
    assert len([t for t in study.trials if t.state.is_finished()]) == 2
    best = json.loads((Path(result["out_dir"]) / "best.json").read_text())
    assert best["storage"] == redacted(url)
    printed = capsys.readouterr()
    assert SECRET not in printed.out + printed.err
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and SECRET.encode() in p.read_bytes()]


def test_an_mlflow_server_on_postgresql_tracks_a_train_run(postgres, tmp_path):
    port = _free_port()
    mlflow = Path(sys.executable).with_name("mlflow")
    server = subprocess.Popen([str(mlflow), "server", "--backend-store-uri", f"{postgres}/mlflow",
                               "--artifacts-destination", str(tmp_path / "store"), "--host", "127.0.0.1",
                               "--port", str(port), "--workers", "1"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    uri = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 120
        while time.time() < deadline and server.poll() is None:
            try:
                with urllib.request.urlopen(f"{uri}/health", timeout=2) as resp:
                    if resp.status == 200:
                        break
            except OSError:
                time.sleep(0.5)
        assert server.poll() is None, server.stderr.read().decode()[-3000:]
        result = train.run(composed(tmp_path, "algo=ddpg", f"tracking.uri={uri}"))
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri=uri)
        run = client.get_run(result["run_id"])
        assert run.info.status == "FINISHED"
        steps = sorted(m.step for m in client.get_metric_history(run.info.run_id, "train/episode_return"))
        assert steps == list(range(12))
        assert "policy.onnx" in {a.path for a in client.list_artifacts(run.info.run_id)}
    finally:
        server.terminate()
        server.wait(timeout=30)


def test_a_missing_driver_names_the_extra(postgres, monkeypatch):
    monkeypatch.setitem(sys.modules, "psycopg", None)  # as without the postgres extra
    with pytest.raises(ConfigError) as err:
        check_uri(f"{postgres}/mlflow")
    assert "pip install -e '.[postgres]'" in str(err.value) and SECRET not in str(err.value)
    with pytest.raises(ConfigError, match=r"\.\[postgres\]"):
        tune.check_storage(f"{postgres}/optuna")


def test_libpqs_forms_of_a_password_connect_and_are_written_nowhere(postgres, tmp_path, monkeypatch, capsys):
    """Issue 35, High 1: libpq's socket form (no host; host and port as query keys) as tracking.uri trains a run,
    and a percent-encoded key that libpq decodes (passwor%64) opens a store; neither password is in any stream,
    file (the run dir, MLflow's artifacts: ./mlruns here) or MLflow param or tag."""
    import psycopg

    with psycopg.connect(f"{postgres}/postgres", autocommit=True) as con:  # a store of its own: the server's
        con.execute("CREATE DATABASE libpq")                                # experiments log to the server only
    port = postgres.rpartition(":")[2]
    socket_form = f"postgresql://{USER}:{SECRET}@/libpq?host=127.0.0.1&port={port}"
    encoded_key = f"postgresql:///optuna?host=127.0.0.1&port={port}&user={USER}&passwor%64={SECRET}"
    check_uri(encoded_key)  # it connects: the password is live
    monkeypatch.chdir(tmp_path)
    result = run_stage(train.run, composed(tmp_path, "algo=ppo", "shaping=none", "train.episodes=4",
                                           f"tracking.uri='{socket_form}'", f"tune.storage='{encoded_key}'"))
    printed = capsys.readouterr()
    assert SECRET not in printed.out + printed.err
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and SECRET.encode() in p.read_bytes()]
    config = (Path(result["run_dir"]) / "config.yaml").read_text()
    assert "uri: postgresql://***@/libpq?host=***&port=***" in config
    assert "storage: postgresql:///optuna?host=***&port=***&user=***&passwor%64=***" in config
    from mlflow.tracking import MlflowClient

    run = MlflowClient(tracking_uri=socket_form).get_run(result["run_id"])
    assert run.info.status == "FINISHED"
    assert not [v for v in [*run.data.params.values(), *run.data.tags.values()] if SECRET in v]
