"""Stage train: an algorithm (conf/algo/: ppo, ddpg, td3, sac) on the world, with a reward shaping, tracked in MLflow.

    python -m pipeline.train algo=ppo shaping=lyapunov seed=0 [experiment=smoke] [resume=true]
    python -m pipeline.train -m algo=ppo,ddpg shaping=none,lyapunov seed=0,1,2 [hydra/launcher=joblib]

Writes run_dir (artifacts/runs/<experiment>/<algo>-<shaping>/s<seed>/, inside artifacts_dir): run.json (the
MLflow run id, written before training starts: it marks the folder as ours), checkpoint.pt (atomic, every
train.checkpoint_every episodes; tensors, numbers and strings only, loaded with weights_only=True), and at the
end config.yaml, episodes.csv, policy.pt (TorchScript) and policy.onnx, all logged to the run's MLflow artifacts.

`run(cfg)` is `plan(cfg)` (every check, reads only) then `Session(cfg, plan).train()` (every side effect):
nothing is written, created or deleted before all checks have passed. It raises ConfigError or NaNError;
pipeline.cli turns them into exit statuses 2 and 3.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from rsl_rl.utils import resolve_callable
from tqdm import tqdm

import envs
from envs.config import CONF_DIR, ConfigError, load_group_file, choose, is_int, require, to_dict
from pipeline import checkpoint
from envs.atomic import STAGING, staged
from envs.machine import machine
from pipeline.cli import stage_main
from pipeline.lock import contents, one_writer
from pipeline.errors import NaNError
from pipeline.paths import check_writable, confine
from pipeline.policy_io import export_policy
from pipeline.precision import PRECISIONS
from pipeline.models import MODES, log_policy_model, registered_name
from pipeline.resume import BUDGETS, binding, check_binding, check_fingerprint, fingerprint, read_run
from pipeline.recorder import COLUMNS, EpisodeLog, EpisodeRecorder, final_figures, moving_average
from pipeline.runners import StageRunner, TrainSpec
from pipeline.shaping import tracked_params
from pipeline.tracking import Tracker, check_uri, flatten, git_commit, metric_name, retry
from pipeline.uri import redacted, redacted_config

CHECKPOINT_KEYS = ("trainer", "rows", "env_steps", "wall_time", "torch_rng", "env_rng", "run_id")
"""What every checkpoint holds; one written since resume compared configs also holds "config" (its fingerprint,
pipeline.resume) and "iterations" (the iteration metrics since the checkpoint before it, [name, value, step])."""
EPISODE_METRICS = {"train/episode_return": "return", "train/episode_length": "length", "train/goals": "goals",
                   "train/collision": "collision", "train/env_steps": "env_steps"}
"""MLflow metric (step = episode) -> episodes.csv column."""
MOVING_AVERAGE = "train/return_ma20"
"""MLflow metric (step = episode): the 20-episode moving average of the return, the curve runs compare by."""
MAX_ENVS = 65536
"""The most envs one run steps at once (train.num_envs)."""
RUN_PARAMS = ("env", "algo", "shaping", "train", "seed")
"""The config sections that define a run, logged as its MLflow params (config.yaml keeps the whole config)."""
NOT_PARAMS = ("train.run_dir", "train.progress", "train.overwrite", *BUDGETS)
"""Where a run is written and how it shows progress, not what it is (the run dir is the lyapnav.run_dir tag), and
its budget: a resume may grow it, and MLflow never changes a param, so the budget is a tag (updated on resume) and
the params always equal config.yaml."""
RUN_FILES = ("run.json", "run.json.tmp", "checkpoint.pt", "checkpoint.pt.tmp", "config.yaml", "episodes.csv",
             "policy.pt", "policy.onnx")
"""Everything a run writes into its run dir (the .tmp names: older versions' half-written files): all that
train.overwrite=true deletes, with any staging folder a killed write left (a user's notes.txt stays)."""
RUN_DIR_TAG = "lyapnav.run_dir"  # every train run is tagged with its folder: resume finds a run started there


def runner_class(cfg: DictConfig) -> type[StageRunner]:
    """The runner conf/algo/<name>.yaml names (runner.class_name): what differs between on- and off-policy."""
    name = OmegaConf.select(cfg, "algo.runner.class_name")
    try:
        return resolve_callable(name)
    except Exception:  # absent, not module:Name, or not importable
        raise ConfigError(f"algo.runner.class_name = {name!r} is invalid: conf/algo/{cfg.algo.name}.yaml must name "
                          "the runner as module:Class, e.g. pipeline.runners.off_policy_runner:OffPolicyRunner "
                          "or pipeline.runners.on_policy:OnPolicyRunner.") from None


# a value must have the type its default in conf/ has: train.episodes=true or shaping.eta=abc are refused
TYPES: dict[type, tuple[Callable[[Any], bool], str]] = {
    int: (is_int, "must be an integer"),
    float: (lambda v: isinstance(v, int | float) and not isinstance(v, bool), "must be a number"),
    bool: (lambda v: isinstance(v, bool), "must be true or false"),
    str: (lambda v: isinstance(v, str), "must be a string"),
}


def _check_types(values: Mapping[str, Any], defaults: Mapping[str, Any], prefix: str) -> None:
    """Each value of `values` has the type of its default in `defaults` (a null value stays allowed)."""
    for k, default in defaults.items():
        if k not in values or k == "defaults":
            continue
        value, key = values[k], f"{prefix}{k}"
        if isinstance(default, Mapping):
            if isinstance(value, Mapping):
                _check_types(value, default, f"{key}.")
            continue
        if value is None or (isinstance(default, str) and "${" in default) or type(default) not in TYPES:
            continue
        ok, allowed = TYPES[type(default)]
        require(ok(value), key, value, allowed)


def _check_device(device: Any) -> None:
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError):
        parsed = None
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    ok = parsed is not None and (parsed.type == "cpu" or (parsed.type == "cuda" and (parsed.index or 0) < count))
    require(ok, "device", device, f"must be cpu or cuda[:<index>] ({count} CUDA device(s) on this machine)")


def _class_names(node: Mapping[str, Any], prefix: str):
    """(key, value) of every class_name in a nested config section."""
    for k, v in node.items():
        if isinstance(v, Mapping):
            yield from _class_names(v, f"{prefix}{k}.")
        elif k == "class_name":
            yield f"{prefix}{k}", v


def validate(cfg: DictConfig) -> TrainSpec:
    """Every check of the config alone (files are not read): the first failure is one ConfigError sentence.

    Returns the runner's train spec, the run's one Shaping in it (the runner is built from it)."""
    runner = runner_class(cfg)
    root = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "config.yaml"), resolve=False)
    plain = to_dict(cfg)
    _check_types(plain, {k: v for k, v in root.items() if k not in ("hydra", "tune", "report")}, "")
    for group in ("algo", "shaping"):
        defaults = OmegaConf.to_container(load_group_file(group, plain[group]["name"]), resolve=False)
        _check_types(plain[group], defaults, f"{group}.")
    t = cfg.train
    budgets = {k: t[k] for k in ("episodes", "env_steps") if t[k] is not None}
    require(len(budgets) == 1, "train.episodes", t.episodes, "set exactly one of train.episodes, train.env_steps")
    key, value = next(iter(budgets.items()))
    require(is_int(value) and value > 0, f"train.{key}", value, "must be an integer > 0")
    for k in ("num_envs", "checkpoint_every", "off_policy_chunk_steps", "torch_threads"):
        require(is_int(t[k]) and t[k] > 0, f"train.{k}", t[k], "must be an integer > 0")
    # an env is ~1 kB of state per step and a runner keeps rollouts of it: beyond this, memory runs out first
    require(t.num_envs <= MAX_ENVS, "train.num_envs", t.num_envs, f"must be at most {MAX_ENVS}")
    # torch's generators take seeds below 2^64; evaluation adds its seed offsets (up to 300000) to the seed
    require(is_int(cfg.seed) and 0 <= cfg.seed < 2**63, "seed", cfg.seed, "must be an integer in [0, 2^63)")
    choose(envs.BACKENDS, "backend", cfg.backend)
    choose(PRECISIONS, "train.precision", t.precision)
    _check_device(cfg.device)
    envs.World.from_cfg(cfg.env)
    for key, name in _class_names(plain["algo"], "algo."):
        try:
            resolve_callable(name)
        except Exception:  # an unknown module or name, or a string that is not module:Name
            raise ConfigError(f"{key} = {name!r} is invalid: it must name an importable class as module:Name, "
                              f"as conf/algo/{cfg.algo.name}.yaml does.") from None
    try:
        spec = runner.train_cfg(cfg.algo, cfg.shaping, int(t.num_envs))
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:  # the algorithm's own checks (e.g. eta outside [0, 1])
        raise ConfigError(str(err)) from None
    require(isinstance(t.run_dir, str) and t.run_dir != "", "train.run_dir", t.run_dir, "must be a folder path")
    out = confine(cfg, "train.run_dir", t.run_dir)
    require(out != Path(cfg.artifacts_dir).resolve(), "train.run_dir", t.run_dir,
            "must be a folder inside artifacts_dir, not artifacts_dir itself (evaluations and other runs live there)")
    choose(MODES, "tracking.model", cfg.tracking.model)
    check_uri(cfg.tracking.uri)
    return spec


@dataclass
class Plan:
    """What a run will do, decided by `plan` from the config and the files it finds (nothing written yet)."""

    out: Path
    """The run dir, resolved (inside artifacts_dir)."""
    state: dict[str, Any] | None
    """The checkpoint to continue from (resume=true), loaded with weights_only=True."""
    run_id: str | None
    """The MLflow run to continue: the checkpoint's, or run.json's for a run killed before its first checkpoint."""
    adopt: bool
    """Continue the RUNNING MLflow run tagged with this run dir (run.json written, run id not yet)."""
    replace: str | None
    """train.overwrite=true over our previous run: its folder is deleted; "" or its MLflow run id."""
    spec: TrainSpec
    """What the runner is built from (`validate`'s): the run's train cfg and its one Shaping."""


def read_marker(out: Path) -> dict[str, Any] | None:
    """run.json, the mark of a folder this stage created, or None: {"run_id", "tracking_uri", "run_dir", "seed"}
    (pipeline.resume.binding), and once the run finished "finished": {"episodes", "env_steps"}, what its
    episodes.csv holds (the report checks the two agree). One off its declaration (envs/files.yaml) is refused: a
    folder whose mark cannot be read is not known to be ours, so it is neither resumed nor replaced."""
    return read_run(out, "train.run_dir", "lyapnav cannot tell the folder is its run, so it is left alone; name a "
                    "new or empty folder")


def _write_marker(out: Path, cfg: DictConfig, run_id: str | None, finished: dict[str, int] | None = None) -> None:
    # the machine that wrote it: its numbers are this config and seed's on this CPU (envs/machine.py)
    doc = {**binding(out, cfg.seed, run_id), "tracking_uri": redacted(cfg.tracking.uri), "machine": machine()}
    with staged(out) as tmp:
        (tmp / "run.json").write_text(json.dumps({**doc, **({"finished": finished} if finished else {})}) + "\n")


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint of tensors, numbers, strings and plain containers; anything else is refused unread."""
    try:
        state = checkpoint.read(path)
    except Exception:  # truncated (EOF, zip) or holding other objects (UnpicklingError): never executed
        raise ConfigError(f"resume = True is invalid: {path} cannot be loaded safely (it is truncated or holds "
                          "objects other than tensors, numbers, strings and plain containers); delete it, "
                          "or start anew with train.overwrite=true.") from None
    missing = sorted(set(CHECKPOINT_KEYS) - set(state)) if isinstance(state, dict) else list(CHECKPOINT_KEYS)
    require(not missing, "resume", True, f"{path} is not a train checkpoint (it lacks {', '.join(missing)}); "
            "delete it, or start anew with train.overwrite=true")
    return state


def plan(cfg: DictConfig, spec: TrainSpec | None = None) -> Plan:
    """Check the config (unless `spec`, `validate`'s of it, is given) and the run dir (reading only); decide whether
    to resume, adopt, replace or start."""
    spec = spec or validate(cfg)
    out = confine(cfg, "train.run_dir", cfg.train.run_dir)
    check_writable(out, "train.run_dir")
    marker, ckpt = read_marker(out), out / "checkpoint.pt"
    nonempty = bool(contents(out))
    if cfg.resume and ckpt.exists():
        state = load_checkpoint(ckpt)
        check_binding(marker, out, cfg.seed, state["run_id"])
        require("config" in state, "resume", True, f"{ckpt} records no run config (an older lyapnav wrote it), so "
                "a changed setting could not be told; start anew with train.overwrite=true")
        check_fingerprint(state["config"], cfg, ckpt)
        return Plan(out, state, state["run_id"], False, None, spec)
    if cfg.resume and marker is not None:  # killed before its first checkpoint: continue its MLflow run
        check_binding(marker, out, cfg.seed, None)
        return Plan(out, None, marker["run_id"], marker["run_id"] is None, None, spec)
    require(not nonempty or marker is not None, "train.run_dir", str(out),
            "it is a non-empty folder that no train run created (it has no run.json), so it is left alone; "
            "name a new or empty folder")
    require(not nonempty or cfg.train.overwrite, "train.run_dir", str(out),
            "it holds a previous run (run.json); continue it with resume=true or replace it with "
            "train.overwrite=true")
    return Plan(out, None, None, False, (marker.get("run_id") or "") if nonempty else None, spec)


def _finite(trainer, losses: dict[str, float]) -> bool:
    if not all(math.isfinite(v) for v in losses.values()):
        return False
    return all(bool(torch.isfinite(p).all()) for m in trainer.modules() for p in m.parameters())


def run_params(cfg: DictConfig) -> dict[str, Any]:
    """The MLflow params of a train run: env (with its reward), algo, shaping, train and seed, flattened.

    Every shaping strength is present (shaping.eta = 0 for none): a diff or an axis over it covers every run.
    """
    plain = redacted_config(to_dict(cfg))
    plain["shaping"] = tracked_params(plain["shaping"])
    flat = flatten({k: plain[k] for k in RUN_PARAMS})
    return {k: v for k, v in flat.items() if k not in NOT_PARAMS}


def episode_metrics(rows: list[tuple], i: int) -> dict[str, float]:
    """Episode i's MLflow metrics: its episodes.csv values and the moving average of return up to it."""
    rec = dict(zip(COLUMNS, rows[i]))
    return {**{k: rec[col] for k, col in EPISODE_METRICS.items()}, MOVING_AVERAGE: moving_average(rows, i)}


Callback = Callable[[int, Callable[[], torch.nn.Module], Tracker], None]
"""on_checkpoint(episodes, policy, tracker): called after each checkpoint; may raise to stop the run
(e.g. optuna.TrialPruned, which ends the MLflow run as KILLED and is re-raised)."""
AdvanceHook = Callable[[StageRunner], None]
"""on_advance(trainer): called once before the first advance and after every one (a benchmark's clock and
its stop); may raise to stop the run, as on_checkpoint may."""


class Session:
    """One training, built in memory from a Plan; `train()` makes every side effect (folder, MLflow run, files)."""

    def __init__(self, cfg: DictConfig, plan: Plan):
        self.cfg, self.plan = cfg, plan
        self.ckpt_path = plan.out / "checkpoint.pt"
        torch.manual_seed(cfg.seed)
        torch.set_num_threads(int(cfg.train.torch_threads))
        self.env = envs.make(cfg.env, cfg.train.num_envs, backend=cfg.backend, seed=cfg.seed, device=cfg.device)
        self.log = EpisodeLog()
        self.trainer = runner_class(cfg).for_stage(EpisodeRecorder(self.env, self.log), cfg, cfg.device, plan.spec)
        self.iterations: list[list[Any]] = []  # the checkpoint's iteration metrics (_sync sends those MLflow lacks)
        if plan.state is not None:
            self._restore(plan.state)
        self.logged = 0  # rows of self.log already in MLflow
        self.run_name = f"{cfg.algo.name}-{cfg.shaping.name}-s{cfg.seed}"

    def _restore(self, state: dict[str, Any]) -> None:
        try:
            self.trainer.restore(state["trainer"])
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            first = " ".join(str(err).split())[:200]
            raise ConfigError(f"resume = True is invalid: {self.ckpt_path} does not fit this config ({first}); "
                              "resume with the config it was trained with, or set train.overwrite=true.") from None
        log = self.log
        log.rows, log.env_steps, log.wall_time = [tuple(r) for r in state["rows"]], state["env_steps"], \
            state["wall_time"]
        torch.set_rng_state(state["torch_rng"])
        if "env" in state:  # poses, goals, step counters, layouts, the env's generator: exactly where it was
            self.env.set_state(state["env"])
        else:  # a checkpoint from before env states were saved: the generator only
            self.env.gen.set_state(state["env_rng"])
        self.iterations = list(state.get("iterations", []))

    def _open_run(self, tracker: Tracker) -> None:
        """Continue the plan's MLflow run, or start one (run.json first: a kill leaves no unowned run)."""
        cfg, out = self.cfg, self.plan.out
        run_id = self.plan.run_id
        if self.plan.adopt:
            run_id = next(iter(tracker.running_runs(RUN_DIR_TAG, str(out))), None)
        budget = {k: str(OmegaConf.select(cfg, k)) for k in BUDGETS}  # tags: a resume may grow it
        if tracker.exists(run_id):
            tracker.resume(run_id)
            tracker.tag(budget)
            self._sync(tracker)
            return
        _write_marker(out, cfg, None)
        tags = {"algo": cfg.algo.name, "shaping": cfg.shaping.name, "seed": str(cfg.seed),
                "experiment": cfg.experiment_name, "git_commit": git_commit(), "env": cfg.env.name,
                "backend": cfg.backend, "device": str(cfg.device), RUN_DIR_TAG: str(out), **budget}
        tracker.start(self.run_name, tags, run_params(cfg), entry_point="python -m pipeline.train")
        _write_marker(out, cfg, tracker.run_id)
        self._sync(tracker)

    def _log_iterations(self, tracker: Tracker) -> None:
        """The runner's per-iteration metrics (losses, throughput, reward terms) go through rsl_rl's LogWriter seam
        into the same MLflow run; the episode metrics are the recorder's (one count of each episode)."""
        self.trainer.logger.log_into({"class_name": "pipeline.tracking:MlflowLogWriter",
                                      "tracking_uri": self.cfg.tracking.uri, "run_id": tracker.run_id})

    def _sync(self, tracker: Tracker) -> None:
        """Send what the checkpoint holds and the MLflow run lacks (a kill after the checkpoint, before its metrics
        were written): its episodes and the iteration metrics since the checkpoint before it. The runner then skips
        the iterations the run already has (a stop that flushed past the checkpoint): each step is logged once."""
        rows = self.log.rows
        last = tracker.last_steps([*EPISODE_METRICS, MOVING_AVERAGE]) if rows else {}
        for i, row in enumerate(rows):
            tracker.metrics({k: v for k, v in episode_metrics(rows, i).items() if row[0] > last[k]}, step=row[0])
        logged = retry(lambda: tracker.client.get_run(tracker.run_id)).data.metrics
        # the runner's metrics: neither the recorder's train/* nor evaluate's eval/*
        names = {metric_name(tag) for tag, _, _ in self.iterations} | {k for k in logged
                                                                       if not k.startswith(("train/", "eval/"))}
        through = tracker.last_steps(sorted(names))
        for tag, value, step in self.iterations:
            if step > through[metric_name(tag)]:
                tracker.metric(tag, value, step)
                through[metric_name(tag)] = step
        tracker.flush()
        self.trainer.logger.logged_through = through
        self.logged = len(self.log.rows)

    def _checkpoint(self, tracker: Tracker, t0: float) -> None:
        # checkpoint first, then the episodes it holds to MLflow: a kill between the two is healed by _sync
        log = self.log
        state = {"trainer": self.trainer.state(), "rows": log.rows, "env_steps": log.env_steps,
                 "wall_time": log.wall_time + time.perf_counter() - t0, "torch_rng": torch.get_rng_state(),
                 "env_rng": self.env.gen.get_state(), "env": self.env.state(), "run_id": tracker.run_id,
                 "algo": self.cfg.algo.name, "config": fingerprint(self.cfg),
                 "iterations": [list(m) for m in self.trainer.logger.window]}
        checkpoint.write(state, self.ckpt_path)
        self.trainer.logger.window.clear()  # covered: the next checkpoint holds the iterations after this one
        for i in range(self.logged, len(log.rows)):
            tracker.metrics(episode_metrics(log.rows, i), step=log.rows[i][0])
        self.logged = len(log.rows)
        tracker.flush()
        self.trainer.logger.flush()

    def train(self, on_checkpoint: Callback | None = None, on_advance: AdvanceHook | None = None) -> dict[str, Any]:
        """Create the run dir and the MLflow run (or continue them), train to the budget, write the outputs."""
        cfg, out, log, trainer = self.cfg, self.plan.out, self.log, self.trainer
        tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
        if self.plan.replace is not None:  # train.overwrite=true over our own previous run
            if tracker.exists(self.plan.replace) and tracker.status(self.plan.replace) == "RUNNING":
                old = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
                old.attach(self.plan.replace)
                old.finish("KILLED")
            for name in RUN_FILES:  # ours only: a file we did not write stays, and so does the lock we hold
                (out / name).unlink(missing_ok=True)
        # a write killed mid-way (envs.atomic; a kill in the ONNX export leaves its empty scratch folder): ours by
        # its name, and no other writer's, since this process holds the run dir's lock; resumed or replaced alike
        for left in out.glob(f"{STAGING}*"):
            shutil.rmtree(left, ignore_errors=True)
        out.mkdir(parents=True, exist_ok=True)
        self._open_run(tracker)
        self._log_iterations(tracker)

        budget_key = "episodes" if cfg.train.episodes is not None else "env_steps"
        budget = int(cfg.train[budget_key])
        done_so_far = lambda: log.episodes if budget_key == "episodes" else log.env_steps  # noqa: E731
        every = int(cfg.train.checkpoint_every)
        next_ckpt = (log.episodes // every + 1) * every
        t0 = time.perf_counter()
        bar = tqdm(total=budget, initial=min(done_so_far(), budget),
                   unit=budget_key[:-1] if budget_key == "episodes" else "step",
                   desc=f"{cfg.algo.name}/{cfg.shaping.name}/s{cfg.seed}", file=sys.stderr,
                   disable=not cfg.train.progress)
        steps_at_start = log.env_steps
        try:
            if on_advance is not None:
                on_advance(trainer)
            while done_so_far() < budget:
                before = done_so_far()
                try:
                    trainer.advance()
                    losses = trainer.losses
                except envs.NaNActionError:
                    losses = {"nan": math.nan}  # diverged between two checks: its actions are NaN
                if on_advance is not None:
                    on_advance(trainer)
                if not _finite(trainer, losses):
                    raise NaNError(
                        f"training stopped at episode {log.episodes}: a loss or parameter became NaN; the last "
                        f"good checkpoint is {self.ckpt_path} and the MLflow run {tracker.run_id} is marked FAILED."
                    )
                bar.update(min(done_so_far(), budget) - min(before, budget))
                recent = [r[2] for r in log.rows[-20:]]
                rate = (log.env_steps - steps_at_start) / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix(steps_s=f"{rate:,.0f}", ret=f"{sum(recent) / max(len(recent), 1):.1f}")
                if budget_key == "episodes" and next_ckpt <= log.episodes < budget:
                    self._checkpoint(tracker, t0)
                    if on_checkpoint is not None:
                        on_checkpoint(log.episodes, trainer.policy, tracker)
                    next_ckpt = (log.episodes // every + 1) * every
            bar.close()
            if budget_key == "episodes":
                del log.rows[budget:]  # the last rollout may finish a few more episodes than the budget
            self._checkpoint(tracker, t0)
            _write_outputs(cfg, out, log, trainer, int(self.env.get_observations()["policy"].shape[-1]))
            tracker.artifacts(out / f for f in ("config.yaml", "episodes.csv", "checkpoint.pt", "policy.pt",
                                                "policy.onnx"))
            _write_marker(out, cfg, tracker.run_id, {"episodes": log.episodes, "env_steps": log.env_steps})
            final = {f"train/{k}": v for k, v in final_figures(log.rows).items()}
            # once: a finished run resumed (a kill after this point) has them at this step already
            done = tracker.last_steps(final)
            tracker.metrics({k: v for k, v in final.items() if done[k] < log.episodes}, step=log.episodes)
            version = self._log_model(tracker)
        except NaNError:
            trainer.logger.close()
            tracker.finish("FAILED")
            raise
        except BaseException as err:
            # the tracker always closes: Ctrl-C or a caller's stop (a pruned trial) marks the run KILLED,
            # any other error FAILED
            stopped = isinstance(err, KeyboardInterrupt) or type(err).__name__ == "TrialPruned"
            trainer.logger.close()
            tracker.finish("KILLED" if stopped else "FAILED")
            raise
        trainer.logger.close()
        tracker.finish("FINISHED")
        return {"run_dir": str(out), "run_id": tracker.run_id, "episodes": log.episodes,
                "env_steps": log.env_steps, "final_return_mean100": final["train/final_return_mean100"],
                "model_version": version, "wall_time_s": round(log.wall_time + time.perf_counter() - t0, 1)}

    def _log_model(self, tracker: Tracker) -> str | None:
        """policy.onnx as the run's MLflow model (tracking.model: register | log | none); the version or None."""
        cfg = self.cfg
        if cfg.tracking.model == "none":
            return None
        name = registered_name(cfg.algo.name, cfg.shaping.name) if cfg.tracking.model == "register" else None
        example = self.env.get_observations()["policy"][:4].cpu().numpy()  # real observations, as a user feeds
        tags = {"run": self.run_name, "seed": str(cfg.seed), "experiment": str(cfg.experiment_name)}
        return log_policy_model(cfg.tracking.uri, tracker.run_id, self.plan.out / "policy.onnx", example,
                                int(self.env.num_actions), name, tags)


def run(
    cfg: DictConfig, on_checkpoint: Callback | None = None, on_advance: AdvanceHook | None = None
) -> dict[str, Any]:
    """Train one (algo, shaping, seed) run; returns its final figures.

    Every check (config, run dir, checkpoint, tracking store) passes before anything is written.
    `on_checkpoint` lets a caller (the tune stage) evaluate the policy at intermediate points; `on_advance` lets
    one (a benchmark) time the training loop and stop it.

    Raises:
        ConfigError: Bad input (nothing was written).
        NaNError: Training diverged (the MLflow run is FAILED, the last good checkpoint kept).
    """
    first = plan(cfg)  # every check first: bad input leaves nothing, not even the lock
    with one_writer(first.out, "train.run_dir"):
        # the run dir planned again under the lock: what a writer that held it before us left is what we continue
        return Session(cfg, plan(cfg, first.spec)).train(on_checkpoint, on_advance)


def _write_outputs(cfg: DictConfig, out: Path, log: EpisodeLog, trainer, num_obs: int) -> None:
    (out / "config.yaml").write_text(OmegaConf.to_yaml(redacted_config(to_dict(cfg))))
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        w.writerows(log.rows)
    export_policy(trainer.policy(), num_obs, out)


if __name__ == "__main__":
    stage_main(run)
