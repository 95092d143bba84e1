"""The report's inputs: the matrix's cells, each run's episodes.csv and eval.json, the reward scale."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from envs.config import is_int, require, to_dict
from pipeline.cells import Cell
from pipeline.paths import check_writable, confine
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


def validate(cfg: DictConfig, runs: list[Cell]) -> None:
    """Every check a user can fail, before anything is read in full or written."""
    r = cfg.report
    # the report writes only inside reports_dir (report.out_dir=../../etc is refused, as train's run dirs are)
    check_writable(confine(cfg, "report.out_dir", r.out_dir, "reports_dir"), "report.out_dir")
    require(isinstance(r.window, int) and r.window >= 1, "report.window", r.window, "must be an integer >= 1")
    require(0 < r.confidence < 1, "report.confidence", r.confidence, "must be in (0, 1)")
    require(isinstance(r.rliable.reps, int) and r.rliable.reps >= 100, "report.rliable.reps",
            r.rliable.reps, "must be an integer >= 100")
    require(isinstance(r.rliable.seed, int) and 0 <= r.rliable.seed < 2**32, "report.rliable.seed",
            r.rliable.seed, "must be an integer in [0, 2^32)")
    require(isinstance(r.verdict.familywise, bool), "report.verdict.familywise", r.verdict.familywise,
            "must be true or false")
    require(is_int(r.verdict.reps) and r.verdict.reps >= 100,
            "report.verdict.reps", r.verdict.reps, "must be an integer >= 100")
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
    for c in runs:
        e = read_eval(c.eval_dir)
        require(isinstance(e.get("starts"), dict) and len(e["starts"]) > 0, "evaluate.out_dir",
                str(c.eval_dir), "its eval.json has no 'starts' (an evaluation from an older lyapnav); "
                "rerun the evaluation (dvc repro)")
    check_uri(cfg.tracking.uri)


def read_returns(run_dir: Path) -> np.ndarray:
    """Episode returns of one train run, in episode order."""
    with open(run_dir / "episodes.csv") as fh:
        rows = sorted(csv.DictReader(fh), key=lambda row: int(row["episode"]))
    return np.array([float(row["return"]) for row in rows])


def read_eval(eval_dir: Path) -> dict[str, Any]:
    return json.loads((eval_dir / "eval.json").read_text())


def load(cfg: DictConfig, runs: list[Cell]) -> list[SeedRun]:
    """Every cell's returns and evaluation; the AUC span is the episodes all runs have."""
    returns = [read_returns(c.run_dir) for c in runs]
    span = min(len(x) for x in returns)
    scale = reward_scale(cfg)
    return [SeedRun(c, x, read_eval(c.eval_dir), scale, span) for c, x in zip(runs, returns)]


def start_modes(runs: list[SeedRun]) -> list[str]:
    """The evaluation start modes every cell has, in the first cell's order."""
    common = set.intersection(*(set(r.eval["starts"]) for r in runs))
    return [s for s in runs[0].eval["starts"] if s in common]
