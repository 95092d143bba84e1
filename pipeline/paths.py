"""Where a stage may write: inside artifacts_dir (runs, evaluations, trials) or reports_dir (reports).

A stage's output folder that resolves outside its root (`train.run_dir=../../etc/x`) is refused with one
sentence; to write on a shared file system on purpose, point the root there (`artifacts_dir=/mnt/shared/x`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from envs.config import ConfigError, require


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


__all__ = ["ConfigError", "check_writable", "confine"]
