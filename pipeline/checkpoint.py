"""The one checkpoint writer and reader of the train stage (every runner's state goes through them).

A checkpoint holds tensors, numbers, strings and plain containers only, so `read` loads it with
``weights_only=True``: a checkpoint cannot run code. `write` is the one atomic write (``envs.atomic``): a
kill mid-write leaves the previous checkpoint intact.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from envs.atomic import staged


def write(state: Any, path: Path) -> None:
    """Write `state` to `path` atomically."""
    with staged(path.parent) as tmp:
        torch.save(state, tmp / path.name)


def read(path: Path) -> Any:
    """What `write` wrote; anything but tensors, numbers, strings and containers is refused unread (it raises)."""
    return torch.load(path, weights_only=True)
