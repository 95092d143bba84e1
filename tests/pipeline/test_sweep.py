"""Hydra multirun sweeps of the train stage: one run dir and one MLflow run per job, in one SQLite store."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mlflow.tracking import MlflowClient

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 6  # experiment=smoke, cut to 6 episodes (one checkpoint at 4)


def sweep(tmp: Path, *overrides: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """python -m pipeline.train -m ... on the smoke experiment, every output inside tmp (`env`: the process's
    environment, default this one's)."""
    cmd = [sys.executable, "-m", "pipeline.train", "-m", "experiment=smoke", f"train.episodes={EPISODES}",
           "train.progress=false",
           f"artifacts_dir={tmp / 'artifacts'}", f"tracking.uri=sqlite:///{tmp / 'mlflow.db'}",
           f"hydra.sweep.dir={tmp / 'multirun'}", *overrides]
    return subprocess.run(cmd, cwd=tmp, env={**(env or os.environ), "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True, timeout=600)


def check_one_run_per_job(tmp: Path, jobs: set[tuple[str, str]]) -> None:
    """Each (algo, seed) job: its own run dir with every episode, one FINISHED MLflow run, every metric."""
    for algo, seed in jobs:
        run_dir = tmp / "artifacts" / "runs" / "smoke" / f"{algo}-lyapunov" / f"s{seed}"
        rows = (run_dir / "episodes.csv").read_text()
        assert len(rows.strip().splitlines()) == EPISODES + 1
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("lyapnav-smoke").experiment_id])
    assert sorted((r.data.tags["algo"], r.data.tags["seed"]) for r in runs) == sorted(jobs)
    for r in runs:
        assert r.info.status == "FINISHED"
        history = client.get_metric_history(r.info.run_id, "train/episode_return")
        assert sorted(m.step for m in history) == list(range(EPISODES))  # no metric lost to a locked database


def test_joblib_grid_writes_one_mlflow_run_per_job(tmp_path):
    proc = sweep(tmp_path, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "algo=ppo,ddpg", "seed=0,1")
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_one_run_per_job(tmp_path, {(a, s) for a in ("ppo", "ddpg") for s in ("0", "1")})


def test_basic_launcher_runs_the_jobs_one_after_another(tmp_path):
    proc = sweep(tmp_path, "algo=ppo,ddpg")
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_one_run_per_job(tmp_path, {("ppo", "0"), ("ddpg", "0")})
