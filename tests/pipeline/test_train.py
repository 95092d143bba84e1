"""The train stage end to end on the smoke experiment: outputs, MLflow, determinism, resume, NaN, bad input."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from envs.config import ConfigError
from envs.machine import machine
from pipeline import train

ROOT = Path(__file__).resolve().parents[2]


def smoke_cfg(tmp_path: Path, *overrides: str):
    """The composed smoke config writing into tmp_path (its own MLflow store and artifacts)."""
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[
            "experiment=smoke", "train.progress=false", f"artifacts_dir={tmp_path / 'artifacts'}",
            f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}", *overrides,
        ])


def train_cli(tmp_path: Path, *overrides: str, wait: bool = True):
    """python -m pipeline.train experiment=smoke ... as a user runs it."""
    cmd = [sys.executable, "-m", "pipeline.train", "experiment=smoke", "train.progress=false",
           f"artifacts_dir={tmp_path / 'artifacts'}", f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
           *overrides]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if not wait:
        return subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def run_dir(tmp_path: Path, algo: str, shaping: str = "lyapunov", seed: int = 0) -> Path:
    return tmp_path / "artifacts" / "runs" / "smoke" / f"{algo}-{shaping}" / f"s{seed}"


def read_returns(path: Path) -> list[float]:
    with open(path / "episodes.csv") as fh:
        return [float(r["return"]) for r in csv.DictReader(fh)]


def runs(tmp_path: Path):
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("lyapnav-smoke")
    return client, ([] if exp is None else client.search_runs([exp.experiment_id]))


@pytest.mark.parametrize("algo", ["ppo", "ddpg", "td3", "sac"])
def test_train_writes_outputs_and_one_mlflow_run(tmp_path, algo):
    result = train.run(smoke_cfg(tmp_path, f"algo={algo}"))
    out = run_dir(tmp_path, algo)
    assert result["episodes"] == 12
    for f in ("config.yaml", "episodes.csv", "checkpoint.pt", "policy.pt", "policy.onnx", "run.json"):
        assert (out / f).stat().st_size > 0, f
    assert len(read_returns(out)) == 12
    # the machine behind its numbers: this CPU, the ISA torch dispatches for, the BLAS, torch
    marker = json.loads((out / "run.json").read_text())
    assert marker["machine"] == machine() and marker["machine"]["torch"] == torch.__version__
    assert marker["machine"]["isa"] == torch.backends.cpu.get_cpu_capability() and marker["machine"]["cpu"]
    client, found = runs(tmp_path)
    assert len(found) == 1
    run = found[0]
    assert run.info.status == "FINISHED"
    assert run.data.tags["algo"] == algo and run.data.tags["shaping"] == "lyapunov" and run.data.tags["seed"] == "0"
    assert run.data.tags["experiment"] == "smoke" and len(run.data.tags["git_commit"]) > 0
    assert run.data.params["shaping.eta"] == "0.4"
    # the same metric names for both algorithms, so the MLflow UI compares them
    history = client.get_metric_history(run.info.run_id, "train/episode_return")
    assert sorted(m.step for m in history) == list(range(12))
    assert {"train/episode_length", "train/goals", "train/collision"} <= set(run.data.metrics)
    # per-iteration metrics through rsl_rl's LogWriter seam: losses, throughput and every reward term
    keys = set(run.data.metrics)
    assert any(k.startswith("Loss/") and k != "Loss/learning_rate" for k in keys), keys
    assert {"Loss/learning_rate", "Perf/total_fps", "reward/progress", "reward/goal", "reward/collision"} <= keys
    collision_term = client.get_metric_history(run.info.run_id, "reward/collision")
    assert collision_term and all(-150.0 <= m.value <= 0.0 for m in collision_term)
    assert not any(k.startswith(("Episode/", "Train/mean_reward", "losses/")) for k in keys)  # counted once
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"episodes.csv", "policy.onnx", "policy.pt", "config.yaml", "checkpoint.pt"} <= names


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_a_longer_budget_resumes_the_checkpoint_into_the_same_run(tmp_path, algo):
    first = train.run(smoke_cfg(tmp_path, f"algo={algo}", "train.episodes=8"))
    resumed = train.run(smoke_cfg(tmp_path, f"algo={algo}", "train.episodes=16", "resume=true"))
    assert resumed["run_id"] == first["run_id"] and resumed["episodes"] == 16
    assert len(read_returns(run_dir(tmp_path, algo))) == 16
    client, found = runs(tmp_path)
    assert len(found) == 1 and found[0].info.status == "FINISHED"
    steps = [m.step for m in client.get_metric_history(found[0].info.run_id, "train/episode_return")]
    assert sorted(steps) == list(range(16))


def test_same_seed_same_returns(tmp_path):
    for sub in "abc":
        (tmp_path / sub).mkdir()
    a = train.run(smoke_cfg(tmp_path / "a", "algo=ddpg", "seed=3"))
    b = train.run(smoke_cfg(tmp_path / "b", "algo=ddpg", "seed=3"))
    c = train.run(smoke_cfg(tmp_path / "c", "algo=ddpg", "seed=4"))
    ra, rb, rc = (read_returns(Path(r["run_dir"])) for r in (a, b, c))
    assert ra == rb
    assert ra != rc


def test_killed_run_resumes_into_the_same_mlflow_run(tmp_path):
    overrides = ("algo=ppo", "train.episodes=60", "train.checkpoint_every=10")
    proc = train_cli(tmp_path, *overrides, wait=False)
    ckpt = run_dir(tmp_path, "ppo") / "checkpoint.pt"
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert ckpt.exists() and proc.poll() is None, "no checkpoint appeared before the run ended"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    resumed = train_cli(tmp_path, *overrides, "resume=true")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert len(read_returns(run_dir(tmp_path, "ppo"))) == 60
    client, found = runs(tmp_path)
    assert len(found) == 1 and found[0].info.status == "FINISHED"
    steps = [m.step for m in client.get_metric_history(found[0].info.run_id, "train/episode_return")]
    assert sorted(steps) == list(range(60))  # every episode once: none lost, none logged twice


def test_nan_stops_the_run_keeps_the_checkpoint_and_marks_failed(tmp_path):
    # a learning rate of 1e30 makes DDPG's parameters overflow at its first updates, after the warm-up
    # (800 env steps of random actions) has let the run write a checkpoint
    proc = train_cli(tmp_path, "algo=ddpg", "algo.algorithm.learning_rate=1e30", "algo.num_warmup_steps=800",
                     "train.episodes=400")
    assert proc.returncode == 3, proc.stderr[-2000:]
    err = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "NaN" in err[0] and "checkpoint.pt" in err[0] and "FAILED" in err[0]
    ckpt = run_dir(tmp_path, "ddpg") / "checkpoint.pt"
    assert ckpt.exists()
    import torch

    state = torch.load(ckpt, weights_only=False)
    weights = [t for t in state["trainer"]["alg"]["actor_state_dict"].values()]
    assert all(bool(torch.isfinite(w).all()) for w in weights)  # the last good checkpoint
    _, found = runs(tmp_path)
    assert len(found) == 1 and found[0].info.status == "FAILED"


IN_PROCESS_BAD = [
    ("shaping.eta=1.5", "eta"),
    ("shaping.eta=-0.1", "eta"),
    ("train.episodes=0", "train.episodes = 0 is invalid"),
    ("train.episodes=-5", "train.episodes = -5 is invalid"),
    ("tracking.uri=http://127.0.0.1:9/", "tracking.uri = 'http://127.0.0.1:9/' is invalid"),
    ("tracking.uri=sqlite:////no/such/folder/m.db", "tracking.uri"),
    ("tracking.uri=./mlruns", "tracking.uri = './mlruns' is invalid"),
]


@pytest.mark.parametrize("override, message", IN_PROCESS_BAD)
def test_bad_input_fails_before_any_run_or_file(tmp_path, override, message):
    with pytest.raises(ConfigError, match=None) as err:
        train.run(smoke_cfg(tmp_path, override))
    assert message in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "artifacts").exists()
    assert not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize("override, key", [("algo=nope", "algo"), ("shaping.eta=2", "eta")])
def test_bad_input_on_the_command_line_exits_non_zero(tmp_path, override, key):
    proc = train_cli(tmp_path, override)
    assert proc.returncode != 0 and key in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []
