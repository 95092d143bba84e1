"""python -m pipeline.report [experiment=...]: the report stage's CLI."""

from __future__ import annotations

from pipeline.cli import stage_main
from pipeline.report import run


if __name__ == "__main__":
    stage_main(run)
