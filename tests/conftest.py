"""Shared test fixtures: tiny constants, env factories."""

from __future__ import annotations

import pytest
import torch

import envs

NUM_ENVS = 4


@pytest.fixture(autouse=True)
def _one_thread():
    # tests compare numbers; one thread keeps reductions in one order
    torch.set_num_threads(1)


@pytest.fixture
def env_cfg():
    """The default env config (turtlebot3_stage2, reward=progress) as a DictConfig."""
    return envs.load_env_cfg()


def make_env(cfg, n=NUM_ENVS, backend="batched", seed=0, **overrides):
    """envs.make with dotted-key overrides, e.g. make_env(cfg, **{"max_episode_steps": 5})."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.create(OmegaConf.to_container(cfg))
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value, merge=False)
    return envs.make(cfg, n, backend=backend, seed=seed)


def stage_cli(module: str, cwd, *overrides: str, timeout: int = 300):
    """Run `python -m <module> <overrides>` in `cwd` as a user would (this checkout on PYTHONPATH)."""
    import os
    import subprocess
    import sys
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
