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

``variant.launcher=ray`` sends the cells to a Ray cluster instead (``pip install -e ".[cluster]"``; the address is
``variant.ray_address``, else ``$RAY_ADDRESS``, else ``auto``: the ``ray start --head`` on this machine): one
task per cell, one CPU each, run in this command's working directory, so every node needs the project at the
same absolute path (a shared file system) and a tracking store they all reach (an MLflow server). The cells,
their checks, their dirs, their numbers and the progress lines are the local pool's.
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
import importlib.util
import os
import socket
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from envs.config import ConfigError, choose, is_int, require
from pipeline.cells import Cell, cells, with_values
from pipeline.cli import stage_main
from pipeline.uri import redacted

# stage -> (module with run, the file whose presence marks a finished cell, in the cell's output dir, the module's
# check of one cell: its config and its output dir, reading only)
STAGES = {
    "train": ("pipeline.train", "policy.pt", "plan"),
    "evaluate": ("pipeline.evaluate", "eval.json", "validate"),
}
DONE_WORD = {"train": "trained", "evaluate": "evaluated"}
LAUNCHERS = {"local": "forked workers on this machine's cores", "ray": "one task per cell on a Ray cluster"}
"""variant.launcher: where the cells run."""


def marker(stage: str, cell: Cell) -> Path:
    """The file that marks `cell` as done by `stage`: in its run dir (train) or its eval dir (evaluate)."""
    return (cell.run_dir if stage == "train" else cell.eval_dir) / STAGES[stage][1]


def finished_markers(stage: str, cfg: DictConfig) -> list[Path]:
    """The file that marks each cell of the whole report.matrix as done by `stage` (the pipeline's progress)."""
    return [marker(stage, c) for c in cells(cfg)]


def validate(cfg: DictConfig) -> tuple[str, int | None, list[int]]:
    """(stage, jobs, seeds), every seed's cell checked by its stage's own validation; raises ConfigError. jobs is
    None on Ray with variant.jobs null: as many cells at once as the cluster has CPUs."""
    v = cfg.variant
    stage = str(v.stage)
    choose(STAGES, "variant.stage", stage)
    launcher = str(v.get("launcher", "local"))
    choose(LAUNCHERS, "variant.launcher", launcher)
    if launcher == "ray":
        require(importlib.util.find_spec("ray") is not None, "variant.launcher", launcher,
                'it needs Ray, which is not installed: pip install -e ".[cluster]"')
        address = ray_address(cfg)
        # ray.init raises a bare ValueError for a malformed address: refused here, in one sentence
        require(address == "auto" or _host_port(address) is not None, "variant.ray_address", redacted(address),
                "must be auto, <host>:<port> or ray://<host>:<port> (null: $RAY_ADDRESS, else auto)")
    jobs = v.jobs if v.jobs is not None or launcher == "ray" else os.cpu_count() or 1
    require(jobs is None or (is_int(jobs) and jobs > 0), "variant.jobs", v.jobs,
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
    return stage, None if jobs is None else min(jobs, len(seeds)), seeds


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


def ray_address(cfg: DictConfig) -> str:
    """The Ray cluster of variant.launcher=ray: variant.ray_address, else $RAY_ADDRESS, else auto."""
    return str(cfg.variant.get("ray_address") or os.environ.get("RAY_ADDRESS") or "auto")


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a "[ray://]host:port" address, else None."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    return (host, int(port)) if host and port.isdigit() else None


def _ray_cell(cwd: str, stage: str, cfg_yaml: str) -> dict[str, Any]:
    """A Ray task: one cell in the driver's working directory (relative artifacts_dir and SQLite paths mean what
    they mean there), its output in a scratch log on the node whose tail rides on the error if the cell fails."""
    os.chdir(cwd)
    with tempfile.TemporaryDirectory(prefix="lyapnav-cell-") as scratch:
        log = Path(scratch) / "cell.log"
        try:
            return _run_cell(stage, cfg_yaml, str(log))
        except Exception as err:
            err.add_note(_tail(log))
            raise


class RayPool(Executor):
    """Ray as a concurrent.futures Executor for `run`'s loop: submit(fn, stage, yaml, log) starts `_ray_cell` as a
    one-CPU task and returns its ObjectRef's Future (the local log path is the driver's, unused there)."""

    def __init__(self, address: str) -> None:
        import ray

        def refuse(why: str) -> ConfigError:
            return ConfigError(f"variant.ray_address = {redacted(address)!r} is invalid: {why}; start a cluster "
                               "with `ray start --head`, or set RAY_ADDRESS to its address.")

        where = _host_port(address)
        if where is not None:
            # Ray retries an address where nothing listens for minutes: a plain connect answers in seconds
            try:
                socket.create_connection(where, timeout=5).close()
            except OSError as err:
                raise refuse(f"nothing answers there ({err.strerror or type(err).__name__})") from None
        try:
            # log_to_driver off: a cell's output stays in its scratch log, as in the local pool
            ray.init(address=address, log_to_driver=False, logging_level="WARNING")
        except ConnectionError as err:  # no cluster at "auto", or one that refuses this client (its auth token)
            raise refuse(f"no Ray cluster there accepts this client ({' '.join(str(err).split())[:160]})") from None
        self.ray, self.task = ray, ray.remote(num_cpus=1)(_ray_cell)

    def cpus(self) -> int:
        """The cluster's CPUs: how many one-CPU cells run at once."""
        return max(int(self.ray.cluster_resources().get("CPU", 1)), 1)

    def submit(self, fn, stage: str, cfg_yaml: str, log_path: str) -> Future:  # noqa: ARG002 (fn: _run_cell)
        return self.task.remote(os.getcwd(), stage, cfg_yaml).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        # the driver leaves: Ray ends the tasks it owns (a failed cell's siblings stop, as the local pool's do)
        self.ray.shutdown()


def _cause(err: BaseException) -> BaseException:
    """A Ray task's error as the cell raised it (ConfigError, NaNError: the CLI's exit codes), else `err`."""
    return getattr(err, "cause", None) or err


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
    t0 = time.perf_counter()
    results: dict[int, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="lyapnav-logs-") as logs, _pool(cfg, jobs) as pool:
        if jobs is None:
            jobs = min(pool.cpus(), len(seeds))
        where = "Ray task(s)" if isinstance(pool, RayPool) else "worker(s)"
        print(f"[{stage} {variant}] {len(seeds)} seeds on {jobs} {where}", file=sys.stderr, flush=True)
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
                    err = _cause(err)
                    log = "\n".join(getattr(err, "__notes__", [])) or _tail(Path(logs) / f"s{seed}.log")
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


def _pool(cfg: DictConfig, jobs: int | None) -> Executor:
    """The cells' executor: forked workers of this machine (variant.launcher=local) or a Ray cluster's tasks."""
    if str(cfg.variant.get("launcher", "local")) == "ray":
        return RayPool(ray_address(cfg))
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_MODULES)  # a no-op where __main__ already started the server
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)


if __name__ == "__main__":
    stage_main(run)
