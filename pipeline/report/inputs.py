"""The report's inputs: the matrix's cells, each run's episodes.csv and eval.json, the reward scale."""

from __future__ import annotations

import copy
import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from omegaconf import DictConfig, OmegaConf

from envs.config import ConfigError, is_int, is_real, require, to_dict
from envs.schema import check_file, check_row
from pipeline.cells import Cell
from pipeline.outcomes import exact_rates
from pipeline.params import first_difference
from pipeline.paths import check_writable, confine
from pipeline.resume import read_run
from pipeline.report.measures import MEASURES
from pipeline.tracking import check_uri

# the reward terms that fix the training-return normalisation, by their function name in conf/reward
FLOOR_TERM, REFERENCE_TERM = "collision", "goal_reached"


@dataclass(frozen=True)
class RewardScale:
    """Episode return normalised by the task: (R - floor) / (reference - floor).

    floor is the collision term's weight (-150: an episode that only collides scores 0) and reference the
    goal term's weight (+200: one goal's pay above that floor scores 1). Both come from the reward config,
    not from the runs, so two reports on different seeds share one scale.
    """

    floor: float
    reference: float

    def normalise(self, returns: np.ndarray) -> np.ndarray:
        return (returns - self.floor) / (self.reference - self.floor)


@dataclass(frozen=True)
class SeedRun:
    """One cell's data: training returns (raw env reward, episode order) and its eval.json."""

    cell: Cell
    returns: np.ndarray
    eval: dict[str, Any]
    reward: RewardScale
    span: int
    """Episodes every run of the report has: the training-return AUC is taken over these."""


def reward_scale(cfg: DictConfig) -> RewardScale:
    """The normalisation's floor and reference: the weights of the reward's collision and goal terms."""
    weights = {t.fn: float(t.weight) for t in cfg.env.reward.terms.values()}
    for fn in (FLOOR_TERM, REFERENCE_TERM):
        require(fn in weights, "env.reward.terms", sorted(weights), f"must hold a term with fn '{fn}' "
                "(it fixes the training-return normalisation)")
    scale = RewardScale(weights[FLOOR_TERM], weights[REFERENCE_TERM])
    require(scale.reference > scale.floor, "env.reward.terms", weights,
            f"the '{REFERENCE_TERM}' weight must exceed the '{FLOOR_TERM}' weight")
    return scale


def validate(cfg: DictConfig, runs: list[Cell], differ_in: str | None = None) -> None:
    """Every check a user can fail, before anything is read in full or written (`differ_in`: a contrast report's
    key, see check_sources)."""
    r = cfg.report
    # the report writes only inside reports_dir (report.out_dir=../../etc is refused, as train's run dirs are)
    check_writable(confine(cfg, "report.out_dir", r.out_dir, "reports_dir"), "report.out_dir")
    require(is_int(r.window) and r.window >= 1, "report.window", r.window, "must be an integer >= 1")
    require(is_real(r.confidence) and 0 < r.confidence < 1, "report.confidence", r.confidence, "must be in (0, 1)")
    require(is_int(r.rliable.reps) and r.rliable.reps >= 100, "report.rliable.reps",
            r.rliable.reps, "must be an integer >= 100")
    require(is_int(r.rliable.seed) and 0 <= r.rliable.seed < 2**32, "report.rliable.seed",
            r.rliable.seed, "must be an integer in [0, 2^32)")
    validate_verdict(r.verdict)
    reward_scale(cfg)
    trained = [c for c in runs if (c.run_dir / "episodes.csv").is_file()]
    require(
        len(trained) > 0,
        "experiment_name",
        cfg.experiment_name,
        f"it has no finished train run of report.matrix (none of {runs[0].run_dir.parent}/"
        f"{{{', '.join(sorted({c.run_dir.name for c in runs}))}}} holds episodes.csv); "
        "train and evaluate them first, e.g. with dvc repro",
    )
    missing = [str(c.run_dir / "episodes.csv") for c in runs if c not in trained]
    missing += [str(c.eval_dir / "eval.json") for c in runs if not (c.eval_dir / "eval.json").is_file()]
    require(
        not missing,
        "report.matrix",
        to_dict(r.matrix),
        f"{len(missing)} of its runs are not trained or evaluated yet "
        f"(first: {missing[0] if missing else ''}); run them (dvc repro) or narrow the matrix",
    )
    starts = [list(read_eval(c.eval_dir)["starts"]) for c in runs]
    check_primary(cfg, [s for s in starts[0] if all(s in other for other in starts)] + ["train"])
    check_sources(cfg, runs, differ_in)
    check_uri(cfg.tracking.uri)


def validate_verdict(v: DictConfig) -> None:
    """report.verdict: the primary question, the family-wise alpha, the margins and the power search."""
    keys = [m.key for m in MEASURES]
    require(str(v.primary.measure) in keys, "report.verdict.primary.measure", v.primary.measure,
            "must be one of " + ", ".join(keys))
    require(is_real(v.alpha) and 0 < v.alpha < 0.5, "report.verdict.alpha", v.alpha, "must be in (0, 0.5)")
    # the primary question is decided in both directions: equivalence needs its measure's margin
    require(str(v.primary.measure) in v.margins, "report.verdict.margins", sorted(v.margins), "must declare a "
            f"margin for the primary measure {v.primary.measure!r} (its equivalence test needs one)")
    for key, m in v.margins.items():
        require(key in keys, f"report.verdict.margins.{key}", to_dict(m), "names no measure (one of "
                + ", ".join(keys) + ")")
        require(is_real(m.get("delta")) and m.delta > 0, f"report.verdict.margins.{key}.delta", m.get("delta"),
                "must be a number > 0")
        require(isinstance(m.get("why"), str) and m.why.strip() != "", f"report.verdict.margins.{key}.why",
                m.get("why"), "must say why this margin (the report prints it)")
    p = v.power
    require(is_real(p.target) and 0 < p.target < 1, "report.verdict.power.target", p.target, "must be in (0, 1)")
    require(is_int(p.sims) and p.sims >= 10, "report.verdict.power.sims", p.sims, "must be an integer >= 10")
    grid = list(p.grid)
    require(len(grid) > 0 and all(is_int(n) and n >= 2 for n in grid) and grid == sorted(set(grid)),
            "report.verdict.power.grid", grid, "must list increasing integers >= 2")


def check_primary(cfg: DictConfig, groups: list[str]) -> None:
    """The primary question's group must be one the runs have (an evaluation start mode, or train)."""
    p = cfg.report.verdict.primary
    g = p.group
    require(str(g) in groups, "report.verdict.primary.group", g, "must be one of the groups these runs have: "
            + ", ".join(groups))
    kind = "train" if str(g) == "train" else "eval"
    fits = [m.key for m in MEASURES if m.group == kind]
    require(str(p.measure) in fits, "report.verdict.primary.measure", p.measure, f"is not measured in group {g!r} "
            f"(its measures: {', '.join(fits)})")


# what a run is, in its config.yaml (pipeline.train's RUN_PARAMS and the engine), less what names it
RUN_KEYS = ("env", "algo", "shaping", "train", "backend")
NOT_RUN_KEYS = ("train.run_dir", "train.progress", "train.overwrite")
# what an evaluation is, per start mode in eval.json; its episode seed is offset + seed
EVAL_KEYS = ("episodes", "backend", "pybullet_collision")


def _run_config(cell: Cell) -> dict[str, Any]:
    doc = yaml.safe_load((cell.run_dir / "config.yaml").read_text()) or {}
    out = {k: doc.get(k, "<missing>") for k in RUN_KEYS}
    for dotted in NOT_RUN_KEYS:
        section, _, key = dotted.partition(".")
        if isinstance(out.get(section), dict):
            out[section].pop(key, None)
    e = read_eval(cell.eval_dir)
    out["evaluation"] = {g: {**{k: s.get(k) for k in EVAL_KEYS}, "seed_offset": s.get("episode_seed", 0) - cell.seed}
                         for g, s in e["starts"].items()}
    out["evaluation_backend"] = e.get("backend")
    return out


def _without(conf: dict[str, Any], dotted: str | None) -> dict[str, Any]:
    """A run's config with the dotted key taken out (a copy): what two arms of a contrast may differ in."""
    if dotted is None:
        return conf
    out = copy.deepcopy(conf)
    *path, last = dotted.split(".")
    node = out
    for k in path:
        node = node.get(k) if isinstance(node, dict) else None
    if isinstance(node, dict):
        node.pop(last, None)
    return out


def run_value(cell: Cell, dotted: str) -> Any:
    """The value of a dotted key in the config `cell` was trained with ("<missing>" where it has none)."""
    node: Any = _run_config(cell)
    for k in dotted.split("."):
        node = node.get(k, "<missing>") if isinstance(node, dict) else "<missing>"
    return node


def check_sources(cfg: DictConfig, cells: list[Cell], differ_in: str | None = None) -> None:
    """A pooled report's sources must be one study on other seeds: every run has the config (RUN_KEYS) and
    evaluation settings of its variant's first run in the first source, and that run's reward is this report's
    (the training-return normalisation reads it). A contrast report's two arms (`differ_in`: report.contrast.key)
    may differ in that key too, and nothing else."""
    names = list(dict.fromkeys(c.experiment for c in cells))
    if len(names) < 2:
        return
    where, allowed = (("report.contrast", f"a contrast's arms may differ only in {differ_in} and their seeds")
                      if differ_in else ("report.sources", "pooled sources may differ only in their seeds"))
    refs: dict[str, tuple[Cell, dict[str, Any]]] = {}
    for c in cells:
        if c.experiment == names[0] and c.variant not in refs:
            refs[c.variant] = (c, _without(_run_config(c), differ_in))
    sources = to_dict(OmegaConf.select(cfg, where))
    for ref, conf in refs.values():
        diff = first_difference(conf["env"].get("reward") if isinstance(conf["env"], dict) else None,
                                to_dict(cfg.env.reward), "env.reward")
        if diff:
            key, got, want = diff
            require(False, where, sources, f"{names[0]}'s {ref.variant} runs were trained with {key} = "
                    f"{got!r}, this report's config has {want!r}; report them with their own env and reward")
    for c in cells:
        ref, conf = refs[c.variant]
        if c is ref:
            continue
        diff = first_difference(_without(_run_config(c), differ_in), conf)
        if diff:
            key, got, want = diff
            require(False, where, sources,
                    f"{c.experiment}'s {c.variant} seed {c.seed} differs from {names[0]}'s in {key} ({got!r} vs "
                    f"{want!r}); {allowed}")


def read_returns(run_dir: Path) -> np.ndarray:
    """Episode returns of one train run, in episode order; a file cut short (a row without its newline, a missing
    field, an episode skipped) or a row off its declaration (envs/files.yaml) is refused in one sentence, never read
    as a shorter or wrong curve."""
    path = run_dir / "episodes.csv"
    again = "train it again with train.overwrite=true"
    returns: dict[int, float] = {}
    try:
        text = path.read_text()
    except (OSError, ValueError) as err:  # UnicodeDecodeError: bytes that are no text
        require(False, "train.run_dir", str(run_dir), f"{path} is not an episodes.csv of lyapnav's train stage "
                f"({type(err).__name__}); {again}")
    require(text.endswith("\n"), "train.run_dir", str(run_dir), f"{path} ends mid-row (a cut file)")
    for line, row in enumerate(csv.DictReader(io.StringIO(text)), start=2):
        row = check_row("episodes.csv", row, "train.run_dir", run_dir, f"{path}:{line}", again)
        returns[row["episode"]] = row["return"]
    require(sorted(returns) == list(range(len(returns))), "train.run_dir", str(run_dir),
            f"{path} skips episodes")
    return np.array([returns[i] for i in range(len(returns))])


def _refuse_constant(name: str) -> float:
    raise ValueError(name)


def read_eval(eval_dir: Path) -> dict[str, Any]:
    """eval.json, strict JSON (NaN or Infinity in it is refused: it would reach metrics.json as a bare NaN), with
    every start mode's rates computed from its outcome counts (pipeline.outcomes.exact_rates: k / n, never the
    stored float; an eval.json without counts is refused)."""
    path = eval_dir / "eval.json"
    try:
        doc = json.loads(path.read_text(), parse_constant=_refuse_constant)
    except ValueError as err:  # JSONDecodeError is one
        raise ConfigError(f"evaluate.out_dir = {str(eval_dir)!r} is invalid: {path} is not strict JSON "
                          f"({' '.join(str(err).split())[:120]}); rerun the evaluation.") from None
    check_file("eval.json", doc, "evaluate.out_dir", eval_dir, path, "rerun the evaluation (dvc repro; an older "
               "lyapnav's eval.json, without outcome counts, is refused so)")
    starts = doc.get("starts")
    require(isinstance(starts, dict) and len(starts) > 0, "evaluate.out_dir", str(eval_dir),
            "its eval.json has no 'starts' (an evaluation from an older lyapnav); rerun the evaluation (dvc repro)")
    for group, entry in starts.items():
        entry.update(exact_rates(entry, eval_dir, group))
    return doc


def load(cfg: DictConfig, runs: list[Cell]) -> list[SeedRun]:
    """Every cell's returns and evaluation, each cell whole (`check_complete`); the AUC span is the episodes all
    runs have (equal within a variant: a contrast's arms may differ in their budget)."""
    returns = [read_returns(c.run_dir) for c in runs]
    evals = [read_eval(c.eval_dir) for c in runs]
    for c, x, e in zip(runs, returns, evals):
        check_complete(c, len(x), e)
    span = min(len(x) for x in returns)
    scale = reward_scale(cfg)
    return [SeedRun(c, x, e, scale, span) for c, x, e in zip(runs, returns, evals)]


def _yaml_dict(path: Path) -> dict[str, Any]:
    try:
        doc = yaml.safe_load(path.read_text()) if path.is_file() else None
    except (OSError, yaml.YAMLError):
        doc = None
    return doc if isinstance(doc, dict) else {}


def check_complete(cell: Cell, episodes: int, evaluation: dict[str, Any]) -> None:
    """A cell is evidence only whole: episodes.csv holds the budget its config.yaml set (train.episodes; an
    env-steps budget by run.json's finished count), a finished run.json counts the episodes episodes.csv holds, and
    eval.json evaluated this cell's policy in the world it was trained in (other worlds are declared transfers:
    evaluate.worlds, its start modes <start>.<world>). Otherwise one sentence naming the cell."""
    name = f"cell {cell.variant} seed {cell.seed}"
    conf = _yaml_dict(cell.run_dir / "config.yaml")
    train = conf.get("train") if isinstance(conf.get("train"), dict) else {}
    marker = read_run(cell.run_dir, "train.run_dir", f"{name}: train it again with train.overwrite=true") or {}
    finished = {k: v for k, v in (marker.get("finished") or {}).items() if v is not None}
    ran = f"{episodes} episodes ({cell.run_dir / 'episodes.csv'})"
    resume = "finish it with python -m pipeline.train ... resume=true, or narrow the matrix"
    if is_int(train.get("episodes")):
        require(episodes == train["episodes"], "train.run_dir", str(cell.run_dir), f"{name} holds {ran}, its "
                f"config.yaml asks for train.episodes = {train['episodes']} (a run cut short or still training); "
                f"{resume}")
    elif is_int(train.get("env_steps")):
        done = finished.get("env_steps")
        require(is_int(done) and done >= train["env_steps"], "train.run_dir", str(cell.run_dir),
                f"{name} has no finished run of the train.env_steps = {train['env_steps']} its config.yaml asks for "
                f"(its run.json counts {done} env steps); {resume}")
    else:
        require(False, "train.run_dir", str(cell.run_dir), f"{name} has no config.yaml naming its budget "
                "(train.episodes or train.env_steps), so a run cut short could not be told; train it again")
    if "episodes" in finished:
        require(finished["episodes"] == episodes, "train.run_dir", str(cell.run_dir), f"{name}'s run.json says its "
                f"run finished with {finished['episodes']} episodes, but it holds {ran}; train it again with "
                "train.overwrite=true")
    trained = {"world": (conf.get("env") or {}).get("name") if isinstance(conf.get("env"), dict) else None,
               "algo": cell.algo, "shaping": cell.shaping, "seed": cell.seed}
    for key, want in trained.items():
        got = evaluation.get(key)
        require(got is None or want is None or got == want, "evaluate.out_dir", str(cell.eval_dir),
                f"{name} was trained with {key} {want!r} and its eval.json evaluated {key} {got!r}: another "
                "cell's evaluation, or another world's (other worlds are evaluated with evaluate.worlds); evaluate "
                "this cell's own run in its own world")


def json_dict(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text()) if path.is_file() else None
    except (OSError, ValueError):
        doc = None
    return doc if isinstance(doc, dict) else {}


def start_modes(runs: list[SeedRun]) -> list[str]:
    """The evaluation start modes every cell has, in the first cell's order."""
    common = set.intersection(*(set(r.eval["starts"]) for r in runs))
    return [s for s in runs[0].eval["starts"] if s in common]
