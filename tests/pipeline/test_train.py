"""The train stage end to end on the smoke experiment: outputs, MLflow, determinism, resume, bad input."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

ROOT = Path(__file__).resolve().parents[2]


def train(tmp_path: Path, *overrides: str, wait: bool = True, name: str = "run"):
    """python -m pipeline.train experiment=smoke in tmp_path (its own MLflow store and artifacts)."""
    cmd = [sys.executable, "-m", "pipeline.train", "experiment=smoke", "train.progress=false",
           f"artifacts_dir={tmp_path / 'artifacts'}", f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
           *overrides]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if not wait:
        return subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def run_dir(tmp_path: Path, algo: str, shaping: str = "lyapunov", seed: int = 0) -> Path:
    return tmp_path / "artifacts" / "runs" / "smoke" / f"{algo}-{shaping}-s{seed}"


def read_returns(path: Path) -> list[float]:
    with open(path / "episodes.csv") as fh:
        return [float(r["return"]) for r in csv.DictReader(fh)]


def runs(tmp_path: Path):
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("lyapnav-smoke")
    return client, ([] if exp is None else client.search_runs([exp.experiment_id]))


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_train_writes_outputs_and_one_mlflow_run(tmp_path, algo):
    proc = train(tmp_path, f"algo={algo}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = run_dir(tmp_path, algo)
    for f in ("config.yaml", "episodes.csv", "checkpoint.pt", "policy.pt", "policy.onnx", "run.json"):
        assert (out / f).stat().st_size > 0, f
    assert len(read_returns(out)) == 12
    client, found = runs(tmp_path)
    assert len(found) == 1
    run = found[0]
    assert run.info.status == "FINISHED"
    assert run.data.tags["algo"] == algo and run.data.tags["shaping"] == "lyapunov" and run.data.tags["seed"] == "0"
    assert run.data.params["shaping.eta"] == "0.4"
    history = client.get_metric_history(run.info.run_id, "train/episode_return")
    assert sorted(m.step for m in history) == list(range(12))
    assert any(k.startswith("losses/") for k in run.data.metrics)
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"episodes.csv", "policy.onnx", "policy.pt", "config.yaml", "checkpoint.pt"} <= names


def test_same_seed_same_returns(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    for d in (a, b):
        assert train(d, "algo=ddpg", "seed=3").returncode == 0
    assert read_returns(run_dir(a, "ddpg", seed=3)) == read_returns(run_dir(b, "ddpg", seed=3))


def test_killed_run_resumes_into_the_same_mlflow_run(tmp_path):
    overrides = ("algo=ppo", "train.episodes=60", "train.checkpoint_every=10")
    proc = train(tmp_path, *overrides, wait=False)
    ckpt = run_dir(tmp_path, "ppo") / "checkpoint.pt"
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert ckpt.exists() and proc.poll() is None, "no checkpoint appeared before the run ended"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    resumed = train(tmp_path, *overrides, "resume=true")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert len(read_returns(run_dir(tmp_path, "ppo"))) == 60
    client, found = runs(tmp_path)
    assert len(found) == 1 and found[0].info.status == "FINISHED"
    steps = [m.step for m in client.get_metric_history(found[0].info.run_id, "train/episode_return")]
    assert sorted(steps) == list(range(60))  # every episode once: none lost, none logged twice


BAD = [
    ("algo=sac", "algo"),
    ("shaping=magic", "shaping"),
    ("shaping.eta=1.5", "eta"),
    ("train.episodes=0", "train.episodes = 0"),
    ("tracking.uri=http://127.0.0.1:9/", "tracking.uri"),
    ("tracking.uri=sqlite:////no/such/folder/m.db", "tracking.uri"),
]


@pytest.mark.parametrize("override, key", BAD)
def test_bad_input_fails_before_any_run_or_file(tmp_path, override, key):
    proc = train(tmp_path, override)
    assert proc.returncode != 0
    assert key in proc.stderr
    assert not (tmp_path / "artifacts").exists()
    assert runs(tmp_path)[1] == []
