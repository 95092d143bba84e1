"""Where a stage writes: a train run's and an evaluation's folders (the rules every stage and the report resolve
them by), and the check that an output lies inside artifacts_dir (runs, evaluations, trials) or reports_dir.

A stage's output folder that resolves outside its root (`train.run_dir=../../etc/x`) is refused with one
sentence; to write on a shared file system on purpose, point the root there (`artifacts_dir=/mnt/shared/x`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from envs.config import ConfigError, require
from pipeline.uri import redacted


def run_dir(cfg: Any) -> Path:
    """The folder a train run writes: train.run_dir, which conf/ interpolates from artifacts_dir, the experiment,
    algo, shaping and seed (artifacts/runs/<experiment>/<algo>-<shaping>/s<seed>)."""
    return Path(cfg.train.run_dir)


def default_out_dir(cfg: Any, run_dir: Path) -> Path:
    """Where an evaluation of `run_dir` goes when evaluate.out_dir is null (the report reads it there).

    It mirrors the run's place under <artifacts_dir>/runs/<experiment>: runs/paper/ppo-none/s0 is evaluated
    into eval/paper/ppo-none/s0 (beside the run, never inside it: the run dir is the train stage's output).
    """
    root = Path(cfg.artifacts_dir)
    runs = (root / "runs" / str(cfg.experiment_name)).resolve()
    resolved = run_dir.resolve()
    rel = resolved.relative_to(runs) if resolved.is_relative_to(runs) else Path(run_dir.name)
    return root / "eval" / str(cfg.experiment_name) / rel


def model_slug(model_uri: str) -> str:
    """A model URI as a folder and run name: models:/lyapnav-ppo-none/latest -> lyapnav-ppo-none-latest."""
    body = re.sub(r"^[a-z]+:/+", "", redacted(model_uri))
    return re.sub(r"[^A-Za-z0-9._-]+", "-", body).strip("-.") or "model"


def eval_dir(cfg: Any, run_dir: Path) -> Path:
    """The folder an evaluation writes: evaluate.out_dir, or default_out_dir beside the run (or the model's)."""
    if cfg.evaluate.out_dir:
        return Path(cfg.evaluate.out_dir)
    if cfg.evaluate.get("model_uri"):
        return Path(cfg.artifacts_dir) / "eval" / str(cfg.experiment_name) / "models" / model_slug(cfg.evaluate.model_uri)
    return default_out_dir(cfg, run_dir)


def confine(cfg: Any, key: str, path: str | os.PathLike, root_key: str = "artifacts_dir") -> Path:
    """`path` resolved, or ConfigError unless it lies inside the folder `cfg[root_key]` (symlinks followed).

    Args:
        cfg: The composed config (it holds `root_key`).
        key: The config key `path` came from, named in the error (e.g. "train.run_dir").
        path: The output folder.
        root_key: "artifacts_dir" or "reports_dir".
    """
    root_value = cfg[root_key]
    require(isinstance(root_value, str) and root_value != "", root_key, root_value, "must be a folder path")
    root = Path(root_value).resolve()
    target = Path(path).resolve()
    require(target == root or target.is_relative_to(root), key, str(path),
            f"it must lie inside {root_key} = {root_value!r} ({root}); to write elsewhere on purpose, "
            f"set {root_key} to that folder")
    return target


def check_writable(path: Path, key: str) -> None:
    """Raise ConfigError unless `path` exists as a writable folder or can be created (nothing is created)."""
    probe = path
    while not probe.exists():
        probe = probe.parent
    require(probe.is_dir(), key, str(path), f"{probe} is a file, not a folder")
    require(os.access(probe, os.W_OK | os.X_OK), key, str(path), f"the folder {probe} is not writable")


__all__ = ["ConfigError", "check_writable", "confine", "default_out_dir", "eval_dir", "model_slug", "run_dir"]
