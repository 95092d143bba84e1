"""The one checkpoint writer and reader of the train stage (every runner's state goes through them).

A checkpoint holds tensors, numbers, strings and plain containers only, so `read` loads it with
``weights_only=True``: a checkpoint cannot run code. `write` writes beside the target, fsyncs, then renames:
a kill mid-write leaves the previous checkpoint intact.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch


def write(state: Any, path: Path) -> None:
    """Write `state` to `path` atomically."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        torch.save(state, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read(path: Path) -> Any:
    """What `write` wrote; anything but tensors, numbers, strings and containers is refused unread (it raises)."""
    return torch.load(path, weights_only=True)
