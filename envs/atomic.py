"""The one atomic write: what a stage writes is staged in a scratch folder inside its target folder, then
renamed into place, so a reader (or a kill mid-write) sees the previous file or the new one, never half of one.

    with staged(out) as tmp:
        (tmp / "run.json").write_text(...)      # any number of files and folders
    # here out/run.json is the new one; an error inside the block leaves out/ as it was

Every checkpoint, run marker, exported policy, report, tuning output, new MLflow store and compiled step
(envs/step_kernel.py) goes through `staged`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

STAGING = ".staging-"
"""The prefix of a staging folder: a folder of this name that a killed writer left behind is ours to delete."""


def _fsync(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


@contextmanager
def staged(folder: str | os.PathLike, only: tuple[str, ...] | None = None) -> Iterator[Path]:
    """A scratch folder inside `folder` (created if need be) to write into; when the block ends without an error,
    each file and folder written at its top (or only those named `only`) replaces the one of the same name in
    `folder` (files synced to disk first, folders before files), and whatever else is left (an exporter's side
    files) goes with the scratch folder. An error inside the block leaves `folder` as it was."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=STAGING) as tmp:
        scratch = Path(tmp)
        yield scratch
        written = [p for p in scratch.iterdir() if only is None or p.name in only]
        for entry in sorted(written, key=lambda p: (p.is_file(), p.name)):
            target = folder / entry.name
            if entry.is_dir():
                if target.is_dir():
                    shutil.rmtree(target)
            else:
                _fsync(entry)
            os.replace(entry, target)
