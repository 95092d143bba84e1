"""Stage tune: an Optuna study over config values (the shaping's eta by default), a short training per trial.

    python -m pipeline.tune algo=ppo [tune.n_trials=20] [tune.storage=sqlite:///optuna.db] [experiment=...]
    python -m pipeline.tune algo=ddpg tune.storage=postgresql://host/optuna   # same command on each worker

The search space, budget, pruner and evaluation are `conf/tune/<name>.yaml` (`tune=eta` by default). A trial
trains `tune.budget.episodes` episodes with its parameters and is evaluated every `tune.budget.report_every`
episodes (deterministic policy, `tune.eval.episodes` single-goal episodes): the objective is
    success_rate + tie_break * clip(return_mean / return_scale, -1, 1),
reported at each evaluation so the pruner stops poor trials. `tune.n_trials` is the study's total of finished
trials: a rerun continues the study up to it, and workers sharing a storage finish it between them.
Each trial is an MLflow child run of the study's parent run. Writes `tune.out_dir` (reports/tuning/<study>/):
best.json, trials.csv, history.png, intermediate.png and slice_<param>.png.
"""

from __future__ import annotations

import copy
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optuna  # noqa: E402
import sqlalchemy  # noqa: E402
import torch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mlflow.exceptions import MlflowException  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402
from optuna.trial import FrozenTrial, Trial, TrialState  # noqa: E402

from envs import BACKENDS  # noqa: E402
from envs.config import ConfigError, choose, is_int, is_real, require, to_dict  # noqa: E402
from pipeline import train  # noqa: E402
from envs.atomic import staged  # noqa: E402
from pipeline.cli import stage_main  # noqa: E402
from pipeline.evaluate import metrics, rollout  # noqa: E402
from pipeline.policy_io import load_policy  # noqa: E402
from pipeline.errors import NaNError  # noqa: E402
from pipeline.paths import check_writable, confine  # noqa: E402
from pipeline.resume import read_run  # noqa: E402
from pipeline.tracking import (  # noqa: E402
    Tracker,
    check_database,
    check_sqlite_file,
    flatten,
    git_commit,
    store_lock,
)
from pipeline.uri import redacted  # noqa: E402

DONE = (TrialState.COMPLETE, TrialState.PRUNED)
CLAIMED = (*DONE, TrialState.RUNNING)
LIVE = (*CLAIMED, TrialState.WAITING)  # every trial that holds one of the study's n_trials slots
PARENT_ATTR = "mlflow_parent_run_id"
PARENT_WAIT_S = 30.0  # a worker that found the study waits this long for its creator to name the parent run
POLL_S = 2.0  # a worker whose remaining trials are all running elsewhere checks again after this
_ABSENT = object()

PRUNERS: dict[str, Callable[..., optuna.pruners.BasePruner]] = {
    "median": optuna.pruners.MedianPruner,
    "hyperband": optuna.pruners.HyperbandPruner,
    "threshold": optuna.pruners.ThresholdPruner,
    "none": optuna.pruners.NopPruner,
}

# how each `type` of tune.space draws a value; the distribution checks the spec before any study exists
SUGGEST: dict[str, Callable[[Trial, str, dict[str, Any]], Any]] = {
    "float": lambda trial, name, kw: trial.suggest_float(name, **kw),
    "int": lambda trial, name, kw: trial.suggest_int(name, **kw),
    "categorical": lambda trial, name, kw: trial.suggest_categorical(name, **kw),
}
DISTRIBUTIONS: dict[str, Callable[..., optuna.distributions.BaseDistribution]] = {
    "float": optuna.distributions.FloatDistribution,
    "int": optuna.distributions.IntDistribution,
    "categorical": optuna.distributions.CategoricalDistribution,
}

# SQLite lets one writer in at a time: the others wait for the lock instead of failing after 5 s
ENGINE_KWARGS: dict[str, dict[str, Any]] = {"sqlite": {"connect_args": {"timeout": 60}}}


class Surplus(RuntimeError):
    """The trial came after all n_trials slots of the study were taken (workers racing for the last)."""


class TrainingFailed(RuntimeError):
    """The trial's training stopped on its own (a NaN): the trial is FAIL and its slot goes to a new trial."""


class TrialSeededTPE(optuna.samplers.TPESampler):
    """TPE whose random streams restart from (seed, trial number) at each trial.

    One seeded TPE per worker would repeat the same random draws in every worker sharing a study; restarted
    per trial, trial k's draw depends only on the seed, k and the trials finished before it.
    """

    def __init__(self, seed: int, **kwargs: Any):
        super().__init__(seed=seed, **kwargs)
        self._seed = int(seed)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        # TPESampler keeps its streams in _rng and _random_sampler._rng (optuna 5.0): both restart here
        for state in (self._rng, self._random_sampler._rng):
            state.rng.seed([self._seed, trial.number])
        super().before_trial(study, trial)


def _spec(cfg: DictConfig, name: str) -> tuple[str, str, dict[str, Any]]:
    """(config key, type, suggest kwargs) of the search-space entry `name`."""
    spec = to_dict(cfg.tune.space[name])
    return spec.pop("key"), spec.pop("type"), spec


def check_storage(url: str) -> None:
    """Raise ConfigError unless `url` is an RDB storage this process can open, creating nothing on failure."""
    key, shown = "tune.storage", redacted(url)
    try:
        parsed = sqlalchemy.engine.make_url(url)
    except (sqlalchemy.exc.ArgumentError, ValueError):  # ValueError: a port that is not a number
        raise ConfigError(f"{key} = {shown!r} is invalid: use an RDB URL such as sqlite:///optuna.db or "
                          "postgresql://user@host/db.") from None
    if parsed.get_backend_name() == "sqlite":
        # connecting would create the file: check its folder, and that an existing file is a database
        db = parsed.database or ""
        require(db not in ("", ":memory:"), key, shown, "an in-memory SQLite study cannot be shared or "
                "resumed; name a file such as sqlite:///optuna.db")
        check_sqlite_file(Path(db), key, shown, store="Optuna")
        return
    check_database(url, key)


def _check_space(cfg: DictConfig) -> dict[str, dict[str, Any]]:
    """Check tune.space and tune.enqueue; return each parameter's ends: {"low": .., "high": ..} or choices."""
    t = cfg.tune
    require(isinstance(t.space, Mapping) and len(t.space) > 0, "tune.space",
            to_dict(t.space) if t.space else t.space, "must name at least one parameter")
    edges: dict[str, dict[str, Any]] = {}
    for name in t.space:
        at = f"tune.space.{name}"
        raw = t.space[name]
        require(isinstance(raw, Mapping) and {"key", "type"} <= set(raw), at, raw,
                "must be a mapping such as {key: shaping.eta, type: float, low: 0, high: 1}")
        key, kind, kw = _spec(cfg, name)
        choose(SUGGEST, f"{at}.type", kind)
        require(OmegaConf.select(cfg, key, default=_ABSENT) is not _ABSENT, f"{at}.key", key,
                f"must name a value of the composed config (algo={cfg.algo.name}, shaping={cfg.shaping.name} "
                "has none there)")
        if kind == "categorical":
            choices = kw.get("choices")
            require(isinstance(choices, list) and len(choices) > 0, f"{at}.choices", choices,
                    "must be a non-empty list")
            edges[name] = {f"choices[{i}]": c for i, c in enumerate(choices)}
        else:
            low, high = kw.get("low"), kw.get("high")
            numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (low, high))
            require(numeric, f"{at}.low", low, f"and {at}.high = {high!r} must both be numbers")
            require(low < high, f"{at}.low", low,
                    f"must be below {at}.high = {high!r} (the range is empty or inverted)")
            edges[name] = {"low": low, "high": high}
        try:
            DISTRIBUTIONS[kind](**kw)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{at} = {kw!r} is invalid: {str(err).rstrip('.')}.") from None
    for i, fixed in enumerate(to_dict(OmegaConf.create({"e": t.enqueue}))["e"] or []):
        at = f"tune.enqueue[{i}]"
        require(isinstance(fixed, dict) and set(fixed) <= set(t.space), at, fixed,
                "must map parameter names of tune.space (" + ", ".join(t.space) + ") to values")
        for name, value in fixed.items():
            ends = edges[name]
            number = isinstance(value, int | float) and not isinstance(value, bool)
            inside = value in ends.values() if "low" not in ends else number and ends["low"] <= value <= ends["high"]
            require(inside, f"{at}.{name}", value, f"must lie in tune.space.{name} ({list(ends.values())})")
    return edges


def _check_counts(t: DictConfig) -> None:
    """n_trials, budget, evaluation, objective and heartbeat values."""
    def positive_int(key: str, value: Any) -> None:
        require(is_int(value) and value > 0, key, value,
                "must be an integer > 0")

    positive_int("tune.n_trials", t.n_trials)
    positive_int("tune.budget.episodes", t.budget.episodes)
    positive_int("tune.budget.report_every", t.budget.report_every)
    require(t.budget.report_every <= t.budget.episodes, "tune.budget.report_every", t.budget.report_every,
            f"must be at most tune.budget.episodes = {t.budget.episodes}")
    positive_int("tune.eval.episodes", t.eval.episodes)
    choose(BACKENDS, "tune.eval.backend", t.eval.backend)
    bound = 1 / (2 * t.eval.episodes)
    require(is_int(t.eval.seed) and t.eval.seed >= 0, "tune.eval.seed", t.eval.seed, "must be an integer >= 0")
    require(is_real(t.objective.tie_break) and 0 <= t.objective.tie_break < bound, "tune.objective.tie_break", t.objective.tie_break,
            f"must be in [0, {bound:g}) so the return cannot outweigh one episode's success")
    require(is_real(t.objective.return_scale) and t.objective.return_scale > 0, "tune.objective.return_scale", t.objective.return_scale,
            "must be > 0")
    positive_int("tune.heartbeat.interval_s", t.heartbeat.interval_s)
    require(is_real(t.heartbeat.grace_s) and t.heartbeat.grace_s > t.heartbeat.interval_s, "tune.heartbeat.grace_s", t.heartbeat.grace_s,
            f"must exceed tune.heartbeat.interval_s = {t.heartbeat.interval_s}")
    require(is_int(t.heartbeat.max_retry) and t.heartbeat.max_retry >= 0, "tune.heartbeat.max_retry",
            t.heartbeat.max_retry, "must be an integer >= 0")


def make_pruner(t: DictConfig) -> optuna.pruners.BasePruner:
    """The pruner named by tune.pruner.name, with the kwargs of its entry."""
    build = choose(PRUNERS, "tune.pruner.name", t.pruner.name)
    kwargs = to_dict(t.pruner[t.pruner.name]) if t.pruner.get(t.pruner.name) else {}
    try:
        return build(**kwargs)
    except (TypeError, ValueError) as err:
        why = str(err).rstrip(".")
        raise ConfigError(f"tune.pruner.{t.pruner.name} = {kwargs!r} is invalid: {why}.") from None


def make_sampler(t: DictConfig) -> TrialSeededTPE:
    """TPE seeded with tune.seed, with the kwargs of tune.sampler."""
    require(is_int(t.seed), "tune.seed", t.seed,
            "must be an integer")
    kwargs = to_dict(t.sampler) if t.sampler else {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # constant_liar
            return TrialSeededTPE(seed=t.seed, **kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"tune.sampler = {kwargs!r} is invalid: {str(err).rstrip('.')}.") from None


def trial_cfg(cfg: DictConfig, params: dict[str, Any], number: int) -> DictConfig:
    """Trial `number`'s train config: its parameters, the trial budget, own run dir and MLflow experiment."""
    t = cfg.tune
    out = copy.deepcopy(cfg)
    updates = {"train.episodes": t.budget.episodes, "train.env_steps": None,
               "train.checkpoint_every": t.budget.report_every,
               "train.run_dir": f"{t.run_dir}/trial-{number:04d}", "resume": False, "train.overwrite": True,
               "tracking.experiment": t.mlflow_experiment,
               # a trial's policy stays in its run dir: trials must not add versions to lyapnav-<algo>-<shaping>
               "tracking.model": "none"}
    updates |= {_spec(cfg, name)[0]: value for name, value in params.items()}
    for key, value in updates.items():
        OmegaConf.update(out, key, value, merge=False)
    return out


def validate(cfg: DictConfig) -> None:
    """Every check a user can fail, before any storage, study, MLflow run or file exists."""
    t = cfg.tune
    for key, value, root in (("tune.run_dir", t.run_dir, "artifacts_dir"), ("tune.out_dir", t.out_dir, "reports_dir")):
        check_writable(confine(cfg, key, value, root), key)
    _check_counts(t)
    make_pruner(t)
    make_sampler(t)
    edges = _check_space(cfg)
    # the train stage's own checks with each parameter at each end of its range (eta must stay in [0, 1])
    base = {name: next(iter(ends.values())) for name, ends in edges.items()}
    for name, ends in edges.items():
        for end, value in ends.items():
            try:
                train.validate(trial_cfg(cfg, {**base, name: value}, 0))
            except ConfigError as err:
                if _spec(cfg, name)[0] not in str(err):
                    raise
                raise ConfigError(f"tune.space.{name}.{end} = {value!r} is invalid: training refuses it "
                                  f"({str(err).rstrip('.')}).") from None
    check_storage(t.storage)


def score(m: dict[str, float], t: DictConfig) -> float:
    """objective = success_rate + tie_break * clip(return_mean / return_scale, -1, 1)."""
    ret = max(-1.0, min(1.0, m["eval/return_mean"] / t.objective.return_scale))
    return m["eval/success_rate"] + t.objective.tie_break * ret


def evaluate(policy: torch.nn.Module, cfg: DictConfig) -> tuple[float, dict[str, float]]:
    """The objective of `policy` on tune.eval's episodes (the same in every trial) and its metrics."""
    e = cfg.tune.eval
    result, _ = rollout(policy, cfg.env, int(e.episodes), int(e.seed), backend=e.backend)
    m = metrics(result, float(cfg.env.control_dt), float(cfg.env.goal.reach_distance))
    return score(m, cfg.tune), m


def _count(study: optuna.Study, states: tuple[TrialState, ...]) -> int:
    return len(study.get_trials(deepcopy=False, states=states))


class Objective:
    """One trial: train with its parameters, report the objective at each checkpoint, return the final one."""

    def __init__(self, cfg: DictConfig, study: optuna.Study, parent_run_id: str):
        self.cfg, self.study, self.parent_run_id = cfg, study, parent_run_id
        self.trained = 0  # trials this worker trained (finished, pruned or failed)
        self.failed = 0   # ... of which training stopped on a NaN

    def _claim(self, trial: Trial) -> None:
        # trial numbers are dense and assigned in order under a lock on the study: a trial with n_trials
        # live trials ahead of it lost the race for the last slot and must not train
        ahead = sum(t.number < trial.number for t in self.study.get_trials(deepcopy=False, states=LIVE))
        if ahead >= self.cfg.tune.n_trials:
            trial.set_user_attr("surplus", True)
            n = self.cfg.tune.n_trials
            raise Surplus(f"trial {trial.number} is beyond tune.n_trials = {n}; not trained")

    def _child_tags(self, trial: Trial) -> dict[str, str]:
        return {"mlflow.parentRunId": self.parent_run_id, "mlflow.runName": f"trial-{trial.number:04d}",
                "optuna.study": self.study.study_name, "optuna.trial": str(trial.number),
                **{f"optuna.param.{k}": str(v) for k, v in trial.params.items()}}

    def __call__(self, trial: Trial) -> float:
        self._claim(trial)
        params = {name: SUGGEST[_spec(self.cfg, name)[1]](trial, name, _spec(self.cfg, name)[2])
                  for name in self.cfg.tune.space}
        cfg = trial_cfg(self.cfg, params, trial.number)
        out = Path(cfg.train.run_dir)
        trial.set_user_attr("run_dir", str(out))

        def on_checkpoint(episodes: int, policy: Callable[[], torch.nn.Module], tracker: Tracker) -> None:
            value, m = evaluate(policy(), cfg)
            tracker.tag(self._child_tags(trial))
            tracker.metrics({"tune/objective": value, "tune/success_rate": m["eval/success_rate"],
                             "tune/return_mean": m["eval/return_mean"]}, step=episodes)
            # a checkpoint lands a few episodes past its multiple of report_every (envs finish episodes
            # together): report at that multiple, so that the pruner compares every trial at the same steps
            every = int(cfg.train.checkpoint_every)
            trial.report(value, step=episodes // every * every)
            if trial.should_prune():
                raise optuna.TrialPruned(f"objective {value:.4f} at episode {episodes}")

        tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
        self.trained += 1
        try:
            train.run(cfg, on_checkpoint=on_checkpoint)
        except NaNError as err:  # the train stage marked its run FAILED and kept its last good checkpoint
            self.failed += 1
            raise TrainingFailed(f"trial {trial.number}: {err}") from None
        finally:
            # the trial's MLflow run becomes a child of the study's run, however it ended
            marker = read_run(out, "tune.run_dir", "a trial's run dir is the tune stage's alone")
            if marker is not None:
                tracker.attach(marker["run_id"])
                trial.set_user_attr("run_id", tracker.run_id)
                tracker.tag(self._child_tags(trial))
        value, m = evaluate(load_policy(out / "policy.pt", "tune.run_dir"), cfg)
        tracker.metrics({"tune/objective": value, "tune/success_rate": m["eval/success_rate"],
                         "tune/return_mean": m["eval/return_mean"]}, step=int(cfg.train.episodes))
        tracker.flush()
        trial.report(value, step=int(cfg.train.episodes))  # the curve in intermediate.png ends at the budget
        for k in ("eval/success_rate", "eval/return_mean", "eval/collision_rate"):
            trial.set_user_attr(k.removeprefix("eval/"), m[k])
        return value


def open_study(cfg: DictConfig) -> tuple[optuna.Study, bool]:
    """Create the study, or load it if it exists; True when this process created it."""
    t = cfg.tune
    backend = sqlalchemy.engine.make_url(t.storage).get_backend_name()
    # two workers starting on a fresh SQLite file race in its table creation: serialise them
    with store_lock(t.storage), warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # heartbeat options
        retry = optuna.storages.RetryHeartbeatStaleTrialCallback(int(t.heartbeat.max_retry))
        storage = optuna.storages.RDBStorage(
            t.storage, engine_kwargs=ENGINE_KWARGS.get(backend),
            heartbeat_interval=int(t.heartbeat.interval_s), grace_period=int(t.heartbeat.grace_s),
            heartbeat_stale_trial_callback=retry,
        )
        kwargs = {"study_name": t.study_name, "storage": storage, "sampler": make_sampler(t),
                  "pruner": make_pruner(t)}
        try:
            study = optuna.create_study(direction="maximize", **kwargs)
        except optuna.exceptions.DuplicatedStudyError:
            return optuna.load_study(**kwargs), False
    for fixed in to_dict(OmegaConf.create({"e": t.enqueue}))["e"] or []:
        study.enqueue_trial(fixed)
    return study, True


def parent_run(cfg: DictConfig, study: optuna.Study, created: bool) -> Tracker:
    """The study's MLflow run: created by the worker that created the study, resumed by every other."""
    t = cfg.tune
    tracker = Tracker(cfg.tracking.uri, t.mlflow_experiment)
    deadline = time.monotonic() + (0 if created else PARENT_WAIT_S)
    while (run_id := study.user_attrs.get(PARENT_ATTR)) is None and time.monotonic() < deadline:
        time.sleep(0.2)
    if run_id is not None:
        try:
            tracker.client.get_run(run_id)
            tracker.resume(run_id)
            return tracker
        except MlflowException:  # the study was last tracked in another MLflow store
            pass
    tags = {"optuna.study": t.study_name, "optuna.storage": redacted(t.storage), "algo": cfg.algo.name,
            "shaping": cfg.shaping.name, "experiment": cfg.experiment_name, "git_commit": git_commit()}
    params = flatten({"tune": {**to_dict(t), "storage": redacted(t.storage)}, "algo": cfg.algo.name,
                          "shaping": cfg.shaping.name, "seed": cfg.seed})
    tracker.start(t.study_name, tags, params, entry_point="python -m pipeline.tune")
    study.set_user_attr(PARENT_ATTR, tracker.run_id)
    return tracker


def work(cfg: DictConfig, study: optuna.Study, objective: Objective) -> None:
    """Run trials until the study holds tune.n_trials finished ones (or as many trainings failed here)."""
    n = int(cfg.tune.n_trials)
    while _count(study, DONE) < n and objective.failed < n:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # a dead worker's trial: FAIL, then retried as WAITING
        if _count(study, CLAIMED) >= n:
            time.sleep(POLL_S)  # the remaining trials run in other workers: wait for them to finish
            continue
        study.optimize(objective, n_trials=1, catch=(Surplus, TrainingFailed), gc_after_trial=True)


def _save_axes(ax: Any, path: Path, title: str, xlabel: str, ylabel: str, history: bool = False) -> None:
    """Label one of Optuna's matplotlib plots and write it."""
    ax = np.atleast_1d(ax)[0]
    ax.set_title(title, fontsize=11)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if history:
        # trial numbers are integers; the two-entry legend fits inside the axes
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if ax.get_legend() is not None:
            ax.legend(loc="lower right", fontsize=9)
    fig = ax.figure
    fig.set_size_inches(9.0, 5.0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_reports(cfg: DictConfig, study: optuna.Study) -> tuple[dict[str, Any], list[Path]]:
    """best.json, trials.csv and the figures into tune.out_dir (each file replaced atomically); returns them."""
    t = cfg.tune
    trials = study.get_trials(deepcopy=False)
    complete = [tr for tr in trials if tr.state == TrialState.COMPLETE]
    best = max(complete, key=lambda tr: (tr.value, -tr.number)) if complete else None
    ended = [tr for tr in trials if tr.datetime_complete is not None and tr.datetime_start is not None]
    first = min((tr.datetime_start for tr in ended), default=None)
    span = (max(tr.datetime_complete for tr in ended) - first).total_seconds() if ended else 0.0
    doc = {
        "study": t.study_name, "storage": redacted(t.storage), "algo": cfg.algo.name,
        "shaping": cfg.shaping.name, "experiment": cfg.experiment_name, "n_trials": int(t.n_trials),
        "trials": {s.name.lower(): sum(tr.state == s for tr in trials) for s in TrialState},
        "best": None if best is None else {
            "number": best.number, "value": best.value, "params": best.params,
            **{k: best.user_attrs.get(k) for k in ("success_rate", "return_mean", "run_id", "run_dir")}},
        "budget": to_dict(t.budget), "eval": to_dict(t.eval), "objective": to_dict(t.objective),
        "wall_time_s": round(span, 1),  # first trial's start to last trial's end, all workers together
        "trial_time_s": round(sum((tr.datetime_complete - tr.datetime_start).total_seconds() for tr in ended),
                              1),
    }
    out = Path(t.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    count = f"{len(trials)} trial{'s' * (len(trials) != 1)}"
    head = f"{t.study_name} ({count}, {t.budget.episodes} training episodes each)"
    target = "objective (success rate + tie-break)"
    viz = optuna.visualization.matplotlib
    # staged beside the outputs, then moved file by file: a reader (or a second worker) never sees half a file
    with staged(out) as scratch, warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        (scratch / "best.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
        study.trials_dataframe().to_csv(scratch / "trials.csv", index=False)
        _save_axes(viz.plot_optimization_history(study, target_name=target), scratch / "history.png",
                   f"{head}\noptimisation history", "trial number", target, history=True)
        _save_axes(viz.plot_intermediate_values(study), scratch / "intermediate.png",
                   f"{head}\nobjective at each evaluation during training", "training episode", target)
        for name in t.space:
            _save_axes(viz.plot_slice(study, params=[name], target_name=target), scratch / f"slice_{name}.png",
                       f"{head}\n{name} vs objective (complete trials)", name, target)
        written = [out / f.name for f in sorted(scratch.iterdir())]
    return doc, written


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run this worker's share of the study, then write the reports and record the best parameters."""
    validate(cfg)
    t0 = time.perf_counter()
    study, created = open_study(cfg)
    parent = parent_run(cfg, study, created)
    objective = Objective(cfg, study, parent.run_id)
    try:
        work(cfg, study, objective)
        doc, written = write_reports(cfg, study)
    except BaseException:
        parent.finish("KILLED")
        raise
    # the parent records the best parameters: tags (any type) and metrics (numbers, step = finished trials)
    finished = _count(study, DONE)
    if doc["best"] is not None:
        best = doc["best"]
        params = best["params"]
        parent.tag({"best.trial": str(best["number"]), **{f"best.{k}": str(v) for k, v in params.items()}})
        numbers = {f"best/{k}": v for k, v in params.items()
                   if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)}
        parent.metrics({"best/objective": best["value"], **numbers}, finished)
    # only the files this worker wrote: out_dir also holds a second worker's staging dir while it writes,
    # which vanishes under a listing (os.replace keeps each logged file whole)
    parent.artifacts(written)
    parent.finish("FINISHED")
    return {"study": doc["study"], "out_dir": str(cfg.tune.out_dir), "parent_run_id": parent.run_id,
            "trials": doc["trials"], "trained_here": objective.trained, "best": doc["best"],
            "worker_wall_time_s": round(time.perf_counter() - t0, 1)}


if __name__ == "__main__":
    stage_main(run)
