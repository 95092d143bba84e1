"""One writer per output folder: an OS lock (flock) on <folder>/.lock, held for the writer's whole life.

Two `python -m pipeline.train ... seed=7` started at once would both write one run dir (two MLflow runs, two
registry versions, one run.json). The second writer now meets the first one's lock and is refused in one
sentence naming its pid. The lock dies with its process (a killed run leaves no stale lock); the file stays,
emptied, and every check that asks whether a folder is empty or ours ignores it.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from envs.config import ConfigError

LOCK_NAME = ".lock"


def contents(folder: Path) -> list[Path]:
    """What a folder holds besides its writer's lock file."""
    return [p for p in folder.iterdir() if p.name != LOCK_NAME] if folder.is_dir() else []


@contextmanager
def one_writer(folder: Path, key: str) -> Iterator[None]:
    """Hold `folder`'s lock for the block (creating the folder); ConfigError if another process holds it.

    A folder this call created and the block left empty is removed again (a writer that failed before its first
    file leaves nothing behind)."""
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    fh = open(folder / LOCK_NAME, "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "unknown"
        fh.close()  # the folder is the holder's: left as it is
        raise ConfigError(f"{key} = {str(folder)!r} is invalid: another process (pid {holder}) is writing it; "
                          "wait for it to end, or name another folder.") from None
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield
    finally:
        fh.seek(0)
        fh.truncate()
        fh.flush()
        if created and not contents(folder):
            (folder / LOCK_NAME).unlink()
            folder.rmdir()
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()
