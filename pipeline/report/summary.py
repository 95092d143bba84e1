"""All the report's numbers, from the loaded runs: curves and Table 2 per variant, per-seed scores,
their aggregates, and each shaping's comparison with the baseline: P(improvement) and the verdict of its family
(primary or secondary, pipeline/report/hypotheses.py)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from omegaconf import DictConfig

from pipeline.report import hypotheses, stats
from pipeline.report.inputs import SeedRun, start_modes
from pipeline.report.measures import BASELINE, MEASURES, Measure


@dataclass
class Variant:
    """One (algo, shaping): its seeds' runs and smoothed training curves."""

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
    def name(self) -> str:
        return f"{self.algo}-{self.shaping}"

    @property
    def seeds(self) -> list[int]:
        return [r.cell.seed for r in self.runs]


@dataclass(frozen=True)
class Scores:
    """One measure in one group: every variant's per-seed values and their aggregate."""

    group: str
    measure: Measure
    values: dict[str, np.ndarray]
    aggregates: dict[str, stats.Aggregate]


PRIMARY, SECONDARY = "primary", "secondary"


@dataclass(frozen=True)
class Comparison:
    """A shaping against the baseline, for one algorithm and one measure in one group."""

    algo: str
    shaping: str
    group: str
    measure: Measure
    improvement: stats.Improvement
    """P(improvement) with its report.confidence bootstrap CI: descriptive; the verdict rests on `test`."""
    seeds: tuple[int, int]
    """Seeds of the shaped and of the baseline variant."""
    iqm_diff: float
    test: hypotheses.Test
    family: str
    """PRIMARY (report.verdict.primary: one question per algorithm, declared before the data) or SECONDARY
    (every other measure: exploratory, its own family, so it can never move a primary's verdict)."""
    margin: float
    """The equivalence margin of this measure (report.verdict.margins; 0: none declared)."""
    verdict: str = hypotheses.INCONCLUSIVE
    p_difference_adj: float = 1.0
    """Holm-adjusted within the family."""
    p_equivalence_adj: float = 1.0
    shift: float = 0.0
    """Hodges-Lehmann shift shaped - unshaped (the median of the pairwise differences)."""
    shift_ci: tuple[float, float] = (0.0, 0.0)
    """The shifts neither one-sided test rejects at the family's first Holm step, alpha / questions."""
    within_margin: bool = False
    """Equivalence within the margin shown as well: a difference, but a smaller one than the margin."""
    seeds_needed: int | None = None
    """Inconclusive questions: seeds a side for report.verdict.power.target at the effect observed (None: more
    than the grid's largest); decided ones: None."""


@dataclass
class Summary:
    variants: dict[str, Variant]
    groups: dict[str, list[Measure]]
    scores: list[Scores]
    comparisons: list[Comparison]
    episodes: int
    """The span of the training-return AUC."""
    alpha: float
    """Family-wise error of each family of verdicts (report.verdict.alpha)."""


def measure_groups(runs: list[SeedRun]) -> dict[str, list[Measure]]:
    """Each evaluation start mode every cell has gets the "eval" measures; "train" the training ones."""
    groups = {s: [m for m in MEASURES if m.group == "eval"] for s in start_modes(runs)}
    groups["train"] = [m for m in MEASURES if m.group == "train"]
    return {g: ms for g, ms in groups.items() if ms}


def _variants(cfg: DictConfig, runs: list[SeedRun]) -> dict[str, Variant]:
    window, conf = int(cfg.report.window), float(cfg.report.confidence)
    reps, seed = int(cfg.report.rliable.reps), int(cfg.report.rliable.seed)
    variants: dict[str, Variant] = {}
    for r in runs:
        variants.setdefault(r.cell.variant, Variant(r.cell.algo, r.cell.shaping, [])).runs.append(r)
    for v in variants.values():
        # all seeds over the same span (equal unless a run was cut short)
        episodes = min(len(r.returns) for r in v.runs)
        v.curves = np.stack([stats.smooth(r.returns[:episodes], window) for r in v.runs])
        v.mean, v.half = stats.seed_band(v.curves, conf)
        # Table 2: min / max / avg of the seed-mean smoothed curve; avg's CI over each seed's average
        v.table2 = {"min": float(v.mean.min()), "max": float(v.mean.max()), "avg": float(v.mean.mean())}
        v.table2_avg = stats.aggregate(v.curves.mean(axis=1), reps, conf, seed, v.name, "table2/avg")
    return variants


def _pairs(variants: dict[str, Variant]) -> list[tuple[str, str]]:
    """(shaped variant, its baseline) for every shaped variant whose algorithm has a baseline run."""
    return [(n, f"{v.algo}-{BASELINE}") for n, v in variants.items()
            if v.shaping != BASELINE and f"{v.algo}-{BASELINE}" in variants]


def family(cfg: DictConfig, comparisons: list[Comparison], xy: Callable[[Comparison], tuple[np.ndarray, np.ndarray]],
           name: str) -> list[Comparison]:
    """One family's verdicts (Holm at report.verdict.alpha over its questions), shift intervals at its first step's
    level, and the seeds each inconclusive question would need. `xy(c)`: the question's per-seed values, treated
    (shaped) and baseline."""
    v = cfg.report.verdict
    alpha, members = float(v.alpha), [c for c in comparisons if c.family == name]
    if not members:
        return []
    level = alpha / len(members)  # Holm's first step: the strictest any question of the family meets
    out = []
    for c, (verdict, adj_d, adj_e) in zip(members, hypotheses.family([c.test for c in members], alpha)):
        x, y = xy(c)
        pairs = np.subtract.outer(x, y)
        needed = None
        if verdict == hypotheses.INCONCLUSIVE:
            needed = hypotheses.seeds_needed(x, y, c.measure.higher_is_better, c.margin, level, list(v.power.grid),
                                             float(v.power.target), int(v.power.sims), int(cfg.report.rliable.seed))
        out.append(replace(c, verdict=verdict, p_difference_adj=adj_d, p_equivalence_adj=adj_e,
                           within_margin=verdict in (hypotheses.BETTER, hypotheses.WORSE) and adj_e <= alpha,
                           shift=float(np.median(pairs)), shift_ci=hypotheses.shift_ci(x, y, level),
                           seeds_needed=needed))
    return out


def is_primary(cfg: DictConfig, group: str, measure: Measure) -> bool:
    p = cfg.report.verdict.primary
    return group == str(p.group) and measure.key == str(p.measure)


def margin(cfg: DictConfig, measure: Measure) -> float:
    m = cfg.report.verdict.margins.get(measure.key)
    return 0.0 if m is None else float(m.delta)


def compare(cfg: DictConfig, algo: str, treated: str, group: str, m: Measure, x: np.ndarray, y: np.ndarray,
            ax: stats.Aggregate, ay: stats.Aggregate, names: tuple[str, str]) -> Comparison:
    """One question, undecided yet (`family` decides it): the treated arm's per-seed values x against the
    baseline's y, their aggregates ax, ay; `names` (treated, baseline) seed P(improvement)'s resampling."""
    r = cfg.report
    delta = margin(cfg, m)
    imp = stats.improvement(x, y, m.higher_is_better, int(r.rliable.reps), float(r.confidence), int(r.rliable.seed),
                            *names, group, m.key)
    return Comparison(algo, treated, group, m, imp, (len(x), len(y)), ax.iqm - ay.iqm,
                      hypotheses.test(x, y, m.higher_is_better, delta),
                      PRIMARY if is_primary(cfg, group, m) else SECONDARY, delta)


def summarise(cfg: DictConfig, runs: list[SeedRun]) -> Summary:
    r = cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    variants = _variants(cfg, runs)
    groups = measure_groups(runs)
    pairs = _pairs(variants)
    scores, comparisons, values = [], [], {}
    for group, measures in groups.items():
        for m in measures:
            per = {n: np.array([m.per_seed(r, group) for r in v.runs]) for n, v in variants.items()}
            values.update({(group, m.key, v.algo, v.shaping): per[n] for n, v in variants.items()})
            aggs = {n: stats.aggregate(x, reps, conf, seed, n, group, m.key) for n, x in per.items()}
            scores.append(Scores(group, m, per, aggs))
            for n, base in pairs:
                v = variants[n]
                comparisons.append(compare(cfg, v.algo, v.shaping, group, m, per[n], per[base], aggs[n], aggs[base],
                                           (n, base)))
    def xy(c: Comparison) -> tuple[np.ndarray, np.ndarray]:
        return values[(c.group, c.measure.key, c.algo, c.shaping)], values[(c.group, c.measure.key, c.algo, BASELINE)]

    decided = {(c.algo, c.shaping, c.group, c.measure.key): c
               for name in (PRIMARY, SECONDARY) for c in family(cfg, comparisons, xy, name)}
    if r.sequential:
        # a sequential study's seeds were chosen by its interim decisions: the fixed design's tests do not hold
        # for its primaries, AdaStop's decisions do (pipeline.adaptive)
        for k, c in decided.items():
            if c.family == PRIMARY:
                decided[k] = replace(c, verdict=str(r.sequential.decisions[f"{c.algo}-{c.shaping}"]),
                                     p_difference_adj=math.nan, p_equivalence_adj=math.nan, seeds_needed=None)
    comparisons = [decided[(c.algo, c.shaping, c.group, c.measure.key)] for c in comparisons]
    return Summary(variants, groups, scores, comparisons, runs[0].span, float(r.verdict.alpha))
