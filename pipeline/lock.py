"""One writer per output folder, or any number of readers: an OS lock (flock) on the folder itself.

Two `python -m pipeline.train ... seed=7` started at once would both write one run dir (two MLflow runs, two
registry versions, one run.json). A writer holds its folder exclusively for its whole life (`one_writer`: train its
run dir, evaluate its eval dir, the report its out dir); a reader holds the folders it reads shared (`readers`: the
report its cells), so a train that would rewrite a cell (train.overwrite=true) and a report that reads it exclude
each other, and so do two reports into one out dir. The one met second is refused in one sentence.

The lock is taken on the folder's own descriptor, so a reader writes nothing. A writer also notes its pid in
<folder>/.lock for the sentence another writer or reader gets (a report's out dir gets no such file: its folder
holds exactly what the report wrote). Locks die with their process (a killed run leaves no stale lock); the .lock
file stays, emptied, and every check that asks whether a folder is empty or ours ignores it.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from envs.config import ConfigError

LOCK_NAME = ".lock"


def contents(folder: Path) -> list[Path]:
    """What a folder holds besides its writer's lock file."""
    return [p for p in folder.iterdir() if p.name != LOCK_NAME] if folder.is_dir() else []


def _holder(folder: Path) -> str:
    """What holds `folder`: the live writer's pid its .lock names, else a reader (or a writer that notes none)."""
    try:
        pid = int((folder / LOCK_NAME).read_text().strip())
        os.kill(pid, 0)  # a SIGKILLed writer's pid stays in the file: named only while that process lives
    except (OSError, ValueError):
        return "another process is reading or writing it (a report reads its cells, and writes its out dir)"
    return f"another process (pid {pid}) is writing it"


def _flock(folder: Path, mode: int, key: str) -> int:
    """`folder`'s descriptor, locked with `mode` (LOCK_EX or LOCK_SH); ConfigError if a conflicting lock is held."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, mode | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)  # the folder is the holder's: left as it is
        raise ConfigError(f"{key} = {str(folder)!r} is invalid: {_holder(folder)}; wait for it to end, or name "
                          "another folder.") from None
    return fd


@contextmanager
def one_writer(folder: Path, key: str, note_pid: bool = True) -> Iterator[None]:
    """Hold `folder` exclusively for the block (creating the folder); ConfigError if another process holds it.

    `note_pid`: write this process's pid into <folder>/.lock while the block runs. A folder this call created and
    the block left empty is removed again (a writer that failed before its first file leaves nothing behind)."""
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    fd = _flock(folder, fcntl.LOCK_EX, key)
    note = folder / LOCK_NAME
    try:
        if note_pid:
            note.write_text(f"{os.getpid()}\n")
        yield
    finally:
        if note_pid:
            note.write_text("")
        if created and not contents(folder):
            note.unlink(missing_ok=True)
            folder.rmdir()
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


@contextmanager
def readers(folders: Iterable[tuple[Path, str]]) -> Iterator[None]:
    """Hold each existing folder of `folders` ((folder, the key that names it)) shared for the block; ConfigError
    naming the first one a writer holds. Nothing is written."""
    with ExitStack() as stack:
        for folder, key in dict.fromkeys(folders):
            if folder.is_dir():
                fd = _flock(folder, fcntl.LOCK_SH, key)
                stack.callback(os.close, fd)
        yield
