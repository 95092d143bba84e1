"""Stage runner for one variant (algo x shaping): train or evaluate every seed of report.matrix.seed, on every core.

    python -m pipeline.variant variant.stage=train algo=ppo shaping=none [experiment=paper] [variant.jobs=2]
    python -m pipeline.variant variant.stage=evaluate algo=ppo shaping=none

DVC runs one stage at a time; a stage per (algo, shaping) whose seeds run in a process pool keeps every core
busy while keeping DVC's granularity (changing eta in conf/shaping/lyapunov.yaml reruns only the lyapunov
variants). Each seed is still its own cell: its own run dir, its own MLflow run, the same numbers as
`python -m pipeline.<stage> seed=<s>` in a fresh process (a worker reseeds every generator per cell).

Every cell is validated before any worker starts, so bad input writes nothing. Workers are forked from a
forkserver that has already imported the stage (torch, mlflow, pybullet: seconds per process otherwise).
A worker's own output (library banners, exporter chatter) goes to a scratch log that is shown only if the
cell fails; the user sees one line per finished cell: which cell, how many are done, and an ETA.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.forkserver

WORKER_MODULES = ["pipeline.train", "pipeline.evaluate"]
"""What the workers' forkserver imports before it forks any worker: both stages (they share torch and mlflow)."""

if __name__ == "__main__":
    # Start the workers' forkserver before this process's own imports: its ~7 s of imports then run beside
    # ours on another core instead of after them (every variant stage of `dvc repro` pays them once)
    mp.set_forkserver_preload(WORKER_MODULES)
    multiprocessing.forkserver.ensure_running()

import importlib
import os
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from envs.config import CONF_DIR, choose, is_int, require
from pipeline.cells import Cell, cells, with_values
from pipeline.cli import hydra_main, run_stage

# stage -> (module with run, the file whose presence marks a finished cell, in the cell's output dir, the module's
# check of one cell: its config and its output dir, reading only)
STAGES = {
    "train": ("pipeline.train", "policy.pt", "plan"),
    "evaluate": ("pipeline.evaluate", "eval.json", "validate"),
}
DONE_WORD = {"train": "trained", "evaluate": "evaluated"}


def marker(stage: str, cell: Cell) -> Path:
    """The file that marks `cell` as done by `stage`: in its run dir (train) or its eval dir (evaluate)."""
    return (cell.run_dir if stage == "train" else cell.eval_dir) / STAGES[stage][1]


def finished_markers(stage: str, cfg: DictConfig) -> list[Path]:
    """The file that marks each cell of the whole report.matrix as done by `stage` (the pipeline's progress)."""
    return [marker(stage, c) for c in cells(cfg)]


def validate(cfg: DictConfig) -> tuple[str, int, list[int]]:
    """(stage, jobs, seeds), every seed's cell checked by its stage's own validation; raises ConfigError."""
    v = cfg.variant
    stage = str(v.stage)
    choose(STAGES, "variant.stage", stage)
    jobs = v.jobs if v.jobs is not None else os.cpu_count() or 1
    require(is_int(jobs) and jobs > 0, "variant.jobs", v.jobs,
            "must be an integer > 0, or null for every core")
    seeds = list(cfg.report.matrix.seed)
    require(len(seeds) > 0, "report.matrix.seed", seeds, "must list at least one seed")
    module = importlib.import_module(STAGES[stage][0])
    for s in seeds:
        require(is_int(s) and s >= 0, "report.matrix.seed", seeds,
                "must list integers >= 0")
        # the cell's dir too (train.plan: a foreign folder, a previous run without resume), so no seed starts
        # before a later one is refused
        getattr(module, STAGES[stage][2])(with_values(cfg, {"seed": s}))
    return stage, min(jobs, len(seeds)), seeds


def _run_cell(stage: str, cfg_yaml: str, log_path: str) -> dict[str, Any]:
    """In a worker: run one cell with stdout/stderr (the C level too) sent to `log_path`."""
    module = importlib.import_module(STAGES[stage][0])
    cfg = OmegaConf.create(cfg_yaml)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log_path, "w") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            return module.run(cfg)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _minutes(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}m{s:02d}s"


def _tail(path: Path, lines: int = 20) -> str:
    text = path.read_text(errors="replace").splitlines() if path.exists() else []
    return "\n".join("    " + line for line in text[-lines:])


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the stage for every seed of the matrix in `variant.jobs` workers; returns each cell's result."""
    stage, jobs, seeds = validate(cfg)
    markers = finished_markers(stage, cfg)  # resolved once: the folders do not move while cells run
    variant = f"{cfg.algo.name}-{cfg.shaping.name}"
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_MODULES)  # a no-op where __main__ already started the server
    t0 = time.perf_counter()
    results: dict[int, dict[str, Any]] = {}
    print(f"[{stage} {variant}] {len(seeds)} seeds on {jobs} worker(s)", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix="lyapnav-logs-") as logs, \
            ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        pending: dict[Future, tuple[int, float]] = {}
        queue = list(seeds)
        durations: list[float] = []

        def submit() -> None:
            s = queue.pop(0)
            yaml = OmegaConf.to_yaml(with_values(cfg, {"seed": s}))
            pending[pool.submit(_run_cell, stage, yaml, str(Path(logs) / f"s{s}.log"))] = (s, time.perf_counter())

        for _ in range(min(jobs, len(queue))):
            submit()
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                seed, started = pending.pop(fut)
                err = fut.exception()
                if err is not None:
                    for other in pending:
                        other.cancel()
                    log = _tail(Path(logs) / f"s{seed}.log")
                    print(f"[{stage} {variant}] s{seed} failed; its last output:\n{log}", file=sys.stderr, flush=True)
                    raise err
                results[seed] = fut.result()
                now = time.perf_counter()
                durations.append(now - started)
                if queue:
                    submit()
                # ETA: the cells still to finish at the mean cell time so far, shared by the busy workers,
                # less what the running ones have already done
                mean = sum(durations) / len(durations)
                running = [now - t for _, t in pending.values()]
                todo = mean * (len(queue) + len(running)) - sum(min(r, mean) for r in running)
                eta = max(todo, 0.0) / max(min(jobs, len(queue) + len(running)), 1)
                done = sum(m.is_file() for m in markers)
                print(f"[{stage} {variant} {len(results)}/{len(seeds)}] s{seed} done in "
                      f"{durations[-1]:.0f} s · variant ETA {_minutes(eta)} · "
                      f"matrix: {done}/{len(markers)} cells {DONE_WORD[stage]}", file=sys.stderr, flush=True)
    return {"stage": stage, "variant": variant, "jobs": jobs, "wall_time_s": round(time.perf_counter() - t0, 1),
            "cells": [results[s] for s in seeds]}


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage(run, cfg)


if __name__ == "__main__":
    hydra_main(main)
