"""Stage report: does shaping help? rliable statistics over seeds, the paper's reward curves and Table 2.

    python -m pipeline.report [experiment=smoke]

For every cell of report.matrix (algo x shaping x seed) it reads the train run's episodes.csv and the
evaluation's eval.json, and writes into report.out_dir (default reports/): report.md, metrics.json (for
`dvc metrics show`) and results/ (figures, CSV tables, the curve series DVC plots). Then it logs them as the
artifacts of an MLflow run named "report". The same inputs give the same bytes.

One path for every report: arms (what is compared: the matrix's variants, a pooled report's sources, a sequential
study's, or with report.contrast two experiments that differ in one config key) -> inputs (validate, then load
episodes.csv and eval.json) -> summary (all the numbers) -> verdicts (Holm per family, or AdaStop's for a sequential
study's primaries) -> render (report.md from templates/, figures, tables as CSV, metrics.json) -> mlflow_log.
Beside them: measures (the MEASURES table and labels), stats (thin over rliable), hypotheses (the tests).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from pipeline.cells import cells
from pipeline.report import arms, design, failing, render, verdicts
from pipeline.report.arms import Sequential, Spec
from pipeline.report.inputs import load, validate
from pipeline.report.mlflow_log import log_report
from pipeline.report.summary import summarise
from envs.atomic import STAGING, staged
from pipeline.lock import one_writer, readers
from pipeline.tracking import check_uri

__all__ = ["Sequential", "cells", "run", "spec"]


def spec(cfg: DictConfig, sequential: Sequential | None = None) -> Spec:
    """This config's arms and questions, every input a user can get wrong checked first: a contrast report's with
    report.contrast, else the main (or pooled) report's, its primaries AdaStop's where `sequential` is given."""
    if OmegaConf.select(cfg, "report.contrast") is not None:
        key, by_arm = arms.contrast_cells(cfg)
        validate(cfg, by_arm["baseline"] + by_arm["treatment"], differ_in=key)
        return arms.contrast_spec(cfg, key, by_arm)
    s = arms.shaping_spec(cfg, sequential)
    validate(cfg, s.cells)
    return s


def run(cfg: DictConfig, sequential: Sequential | None = None) -> dict[str, Any]:
    """Aggregate this report's arms (pipeline/report/arms.py: report.matrix's variants, or with report.contrast its
    two experiments per variant) into report.out_dir and an MLflow run: summarise -> verdicts -> render.
    `sequential`: AdaStop's design and decisions (pipeline.adaptive), which decide the primaries."""
    check_uri(cfg.tracking.uri)  # first: a damaged store is named as such, whatever else is missing
    failing.validate(cfg)
    commit = design.validate(cfg)
    s = spec(cfg, sequential)
    if commit is not None:
        from mlflow.tracking import MlflowClient

        design.check_runs(commit, s.cells, MlflowClient(str(cfg.tracking.uri)))
    out = Path(cfg.report.out_dir)
    # the cells read shared (a train rewriting one is refused, or refuses us), the out dir exclusively (one report)
    cell_dirs = [(d, k) for c in s.cells for d, k in ((c.run_dir, "train.run_dir"), (c.eval_dir, "evaluate.out_dir"))]
    with readers(cell_dirs), one_writer(out, "report.out_dir", note_pid=False):
        runs = load(cfg, s.cells)
        summary = verdicts.decide(cfg, summarise(cfg, s, runs))
        metrics: dict[str, Any] = {}

        def write(folder: Path) -> None:
            metrics.update(render.WRITERS[s.kind](cfg, summary, runs, folder))

        _swap_in(out, write)
        named = {} if s.contrast else {"variants": sorted(summary.variants)}
        return {"report": str(out / "report.md"), **named, **log_report(cfg, out, metrics)}


def _swap_in(out: Path, write) -> None:
    """`write(folder)` fills a staging folder beside `out`, then its report.md, metrics.json and results/ replace
    out's: an error leaves the previous report whole."""
    for left in out.glob(f"{STAGING}*"):  # a killed report's staging folder (ours by its name; we hold out)
        shutil.rmtree(left, ignore_errors=True)
    # write everything beside the target, then swap it in: an error leaves the previous report whole
    with staged(out) as tmp:
        write(tmp)
