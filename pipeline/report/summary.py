"""All the report's numbers, from an arms specification (pipeline/report/arms.py) and its loaded runs: curves and
Table 2 per arm, per-seed scores, their aggregates, and each question's comparison of its two arms: P(improvement)
and both raw tests (pipeline/report/verdicts.py decides them by family)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from omegaconf import DictConfig

from pipeline.report import hypotheses, stats
from pipeline.report.arms import ALGORITHM, Question, Spec
from pipeline.report.inputs import SeedRun, start_modes
from pipeline.report.measures import MEASURES, Measure


@dataclass
class Variant:
    """One arm (a variant's seeds; in a contrast report, one experiment's): its runs and smoothed training curves."""

    name: str
    """The arm's name (arms.Spec.arms): "ppo-lyapunov", or "ppo-none gazebo" in a contrast report."""
    algo: str
    shaping: str
    runs: list[SeedRun]
    curves: np.ndarray = field(init=False)
    """Each seed's smoothed return over the episodes all its seeds have, [seeds, episodes]."""
    mean: np.ndarray = field(init=False)
    half: np.ndarray | None = field(init=False)
    table2: dict[str, float] = field(init=False)
    table2_avg: stats.Aggregate = field(init=False)

    @property
    def seeds(self) -> list[int]:
        return [r.cell.seed for r in self.runs]


@dataclass(frozen=True)
class Scores:
    """One measure in one group: every arm's per-seed values and their aggregate."""

    group: str
    measure: Measure
    values: dict[str, np.ndarray]
    aggregates: dict[str, stats.Aggregate]


PRIMARY, SECONDARY = "primary", "secondary"
FAMILIES = (PRIMARY, SECONDARY, ALGORITHM)
"""The Holm families, each at family-wise report.verdict.alpha: the shapings' primary questions, their secondary
(exploratory) ones, and the algorithms against each other on the primary measure."""


@dataclass(frozen=True)
class Comparison:
    """One question of the report (arms.Question) for one measure in one group."""

    question: Question
    group: str
    measure: Measure
    improvement: stats.Improvement
    """P(improvement) with its report.confidence bootstrap CI: descriptive; the verdict rests on `test`."""
    seeds: tuple[int, int]
    """Seeds of the treated and of the baseline arm."""
    iqm_diff: float
    test: hypotheses.Test
    family: str
    """PRIMARY (report.verdict.primary: one question per algorithm, declared before the data), SECONDARY
    (every other measure: exploratory, its own family, so it can never move a primary's verdict) or ALGORITHM
    (two algorithms of one shaping on the primary measure, a family of its own)."""
    margin: float
    """The equivalence margin of this measure (report.verdict.margins; 0: none declared)."""
    verdict: str = hypotheses.INCONCLUSIVE
    decided_by: str | None = None
    """None: the verdict is the fixed design's, from the Holm-adjusted p-values below; else the sequential method
    that decided it (arms.Sequential: "AdaStop"), and the p-values below do not hold for it."""
    p_difference_adj: float = 1.0
    """Holm-adjusted within the family."""
    p_equivalence_adj: float = 1.0
    p_mean_adj: float = 1.0
    """The mean-difference permutation test's p, Holm-adjusted within the family (beside the rank test's; the
    verdict rests on the rank test)."""
    shift: float = 0.0
    """Hodges-Lehmann shift treated - baseline (the median of the pairwise differences)."""
    shift_ci: tuple[float, float] = (0.0, 0.0)
    """The shifts neither one-sided test rejects at the family's first Holm step, alpha / questions."""
    within_margin: bool = False
    """Equivalence within the margin shown as well: a difference, but a smaller one than the margin."""
    seeds_needed: int | None = None
    """Inconclusive questions: seeds a side for report.verdict.power.target at the effect observed (None: more
    than the grid's largest); decided ones: None."""
    seeds_assured: int | None = None
    """Inconclusive questions: seeds a side for that target as assurance (the effect resampled too; None: more than
    the grid's largest); decided ones: None."""

    @property
    def key(self) -> tuple[str, str, str, str]:
        """(treated arm, baseline arm, group, measure): unique in a report."""
        return self.question.treated, self.question.baseline, self.group, self.measure.key


@dataclass
class Summary:
    spec: Spec
    variants: dict[str, Variant]
    """Arm name -> its runs and curves, in the spec's order."""
    groups: dict[str, list[Measure]]
    scores: list[Scores]
    comparisons: list[Comparison]
    episodes: int
    """The span of the training-return AUC."""
    alpha: float
    """Family-wise error of each family of verdicts (report.verdict.alpha)."""
    power_target: float
    """The power an inconclusive question's seeds_needed is for (report.verdict.power.target)."""


def measure_groups(runs: list[SeedRun]) -> dict[str, list[Measure]]:
    """Each evaluation start mode every cell has gets the "eval" measures; "train" the training ones."""
    groups = {s: [m for m in MEASURES if m.group == "eval"] for s in start_modes(runs)}
    groups["train"] = [m for m in MEASURES if m.group == "train"]
    return {g: ms for g, ms in groups.items() if ms}


def _variants(cfg: DictConfig, spec: Spec, runs: list[SeedRun]) -> dict[str, Variant]:
    window, conf = int(cfg.report.window), float(cfg.report.confidence)
    reps, seed = int(cfg.report.rliable.reps), int(cfg.report.rliable.seed)
    variants: dict[str, Variant] = {}
    at = 0
    for name, cs in spec.arms.items():  # runs are loaded in spec.cells order
        v = variants[name] = Variant(name, cs[0].algo, cs[0].shaping, runs[at: at + len(cs)])
        at += len(cs)
        # all seeds over the same span (equal unless a run was cut short)
        episodes = min(len(r.returns) for r in v.runs)
        v.curves = np.stack([stats.smooth(r.returns[:episodes], window) for r in v.runs])
        v.mean, v.half = stats.seed_band(v.curves, conf)
        # Table 2: min / max / avg of the seed-mean smoothed curve; avg's CI over each seed's average
        v.table2 = {"min": float(v.mean.min()), "max": float(v.mean.max()), "avg": float(v.mean.mean())}
        v.table2_avg = stats.aggregate(v.curves.mean(axis=1), reps, conf, seed, v.name, "table2/avg")
    return variants


def is_primary(cfg: DictConfig, group: str, measure: Measure) -> bool:
    p = cfg.report.verdict.primary
    return group == str(p.group) and measure.key == str(p.measure)


def margin(cfg: DictConfig, measure: Measure) -> float:
    m = cfg.report.verdict.margins.get(measure.key)
    return 0.0 if m is None else float(m.delta)


def compare(cfg: DictConfig, q: Question, group: str, m: Measure, per: dict[str, np.ndarray],
            aggs: dict[str, stats.Aggregate]) -> Comparison:
    """One question asked of one measure, undecided yet (verdicts.decide decides it): the treated arm's per-seed
    values against the baseline's; the arms' names seed P(improvement)'s resampling."""
    r = cfg.report
    delta = margin(cfg, m)
    x, y = per[q.treated], per[q.baseline]
    imp = stats.improvement(x, y, m.higher_is_better, int(r.rliable.reps), float(r.confidence), int(r.rliable.seed),
                            q.treated, q.baseline, group, m.key)
    family = ALGORITHM if q.between == ALGORITHM else PRIMARY if is_primary(cfg, group, m) else SECONDARY
    return Comparison(q, group, m, imp, (len(x), len(y)), aggs[q.treated].iqm - aggs[q.baseline].iqm,
                      hypotheses.test(x, y, m.higher_is_better, delta), family, delta)


def ask(cfg: DictConfig, questions: list[Question], group: str, m: Measure, per: dict[str, np.ndarray],
        aggs: dict[str, stats.Aggregate]) -> list[Comparison]:
    """Every question asked of one measure (compare), but the which-algorithm ones only of the primary measure:
    their family is the paper's PPO-against-DDPG claim on it, no more. The report's rule, and recount's."""
    return [compare(cfg, q, group, m, per, aggs) for q in questions if q.between != ALGORITHM or is_primary(cfg, group, m)]


def summarise(cfg: DictConfig, spec: Spec, runs: list[SeedRun]) -> Summary:
    """Every arm's per-seed values and aggregates per group and measure, and every question of the spec asked of
    each (P(improvement), both raw tests), undecided: verdicts.decide decides them by family. `runs`: spec.cells
    loaded, in that order."""
    r = cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    variants = _variants(cfg, spec, runs)
    groups = measure_groups(runs)
    scores, comparisons = [], []
    for group, measures in groups.items():
        for m in measures:
            per = {n: np.array([m.per_seed(x, group) for x in v.runs]) for n, v in variants.items()}
            aggs = {n: stats.aggregate(x, reps, conf, seed, n, group, m.key) for n, x in per.items()}
            scores.append(Scores(group, m, per, aggs))
            comparisons += ask(cfg, spec.questions, group, m, per, aggs)
    return Summary(spec, variants, groups, scores, comparisons, min(x.span for x in runs), float(r.verdict.alpha),
                   float(r.verdict.power.target))
