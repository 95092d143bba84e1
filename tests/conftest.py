"""Shared test fixtures: tiny constants, env factories."""

from __future__ import annotations

import os
import random
import shutil
import sys

import pytest
import torch

import envs

NUM_ENVS = 4

# ROS 2 (tests/ros/): every node a test starts, in this process or a child, discovers its peers on the loopback
# interface only, in a domain of its own; without these, DDS discovery multicasts on the machine's network. Set once
# per test process (a module's ros_world child and its test's nodes must share the domain), inherited by children.
# pytest-xdist's workers share one random run id: each takes its own domain from it, so two workers' graphs (the same
# topic names) never meet.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw")
_run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
_base = int(_run, 16) if _run else random.SystemRandom().randrange(100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(1 + (_base + int(_worker if _worker.isdigit() else 0)) % 100)
os.environ.pop("ROS_STATIC_PEERS", None)


@pytest.fixture(autouse=True)
def _one_thread():
    # tests compare numbers; one thread keeps reductions in one order
    torch.set_num_threads(1)


@pytest.fixture
def env_cfg():
    """The default env config (turtlebot3_stage2, reward=progress) as a DictConfig."""
    return envs.load_env_cfg()


@pytest.fixture(scope="session")
def _migrated_store(tmp_path_factory):
    """An empty MLflow SQLite store, created once per test process by the stage's own code."""
    from pipeline import tracking

    path = tmp_path_factory.mktemp("store-template") / "mlflow.db"
    tracking._create_sqlite_store(f"sqlite:///{path}")
    return path


@pytest.fixture(autouse=True)
def _fresh_stores_copy_one_migrated_store(request, monkeypatch):
    # MLflow builds a new SQLite store by running every schema migration (2-5 s); in this process a new store
    # is a copy of one it migrated, put in place as the stage puts a store it made (staged, then renamed).
    # Processes a test starts still migrate their own, so the stage's creation stays tested.
    if "pipeline.tracking" not in sys.modules:  # a test that never tracks: nothing to speed up
        return
    tracking = sys.modules["pipeline.tracking"]
    template = request.getfixturevalue("_migrated_store")

    def create(uri: str) -> None:
        if not uri.startswith("sqlite:///") or tracking.sqlite_path(uri).exists():
            return
        db = tracking.sqlite_path(uri)
        staged = db.with_name(db.name + ".creating")
        shutil.copyfile(template, staged)
        os.replace(staged, db)

    monkeypatch.setattr(tracking, "_create_sqlite_store", create)


def make_env(cfg, n=NUM_ENVS, backend="batched", seed=0, **overrides):
    """envs.make with dotted-key overrides, e.g. make_env(cfg, **{"max_episode_steps": 5})."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.create(OmegaConf.to_container(cfg))
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value, merge=False)
    return envs.make(cfg, n, backend=backend, seed=seed)


def stage_cli(module: str, cwd, *overrides: str, timeout: int = 300):
    """Run `python -m <module> <overrides>` in `cwd` as a user would (this checkout on PYTHONPATH)."""
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    return subprocess.run([sys.executable, "-m", module, *overrides], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(root)}, timeout=timeout)


def pytest_collection_modifyitems(config, items):
    # pytest-xdist (`-n 2 --dist loadgroup`, the README's command): a file's tests stay on one worker, so its
    # module fixtures are built once; the files marked xdist_group("smoke_pipeline") share that worker's one
    # run of the DVC smoke pipeline
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.name))
