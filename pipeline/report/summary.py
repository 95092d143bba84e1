"""All the report's numbers, from the loaded runs: curves and Table 2 per variant, per-seed scores,
their aggregates, and each shaping's P(improvement) over the baseline with its verdict."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from omegaconf import DictConfig

from pipeline.report import stats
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


@dataclass(frozen=True)
class Comparison:
    """A shaping against the baseline, for one algorithm and one measure in one group."""

    algo: str
    shaping: str
    group: str
    measure: Measure
    improvement: stats.Improvement
    verdict: str
    seeds: tuple[int, int]
    """Seeds of the shaped and of the baseline variant."""
    iqm_diff: float
    resolvable: bool = True
    """Whether these seed counts can support a verdict at the report's level (stats.resolvable); if not, the
    verdict is "no difference shown" whatever the interval says."""


@dataclass
class Summary:
    variants: dict[str, Variant]
    groups: dict[str, list[Measure]]
    scores: list[Scores]
    comparisons: list[Comparison]
    episodes: int
    """The span of the training-return AUC."""
    verdict_level: float
    """The level of the P(improvement) intervals the verdicts read (family-wise over all comparisons)."""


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


def verdict_level(confidence: float, comparisons: int, familywise: bool) -> float:
    """The level of the P(improvement) intervals that verdicts read.

    A report asks one question per (algorithm, shaping, measure) at once; at 95% each, 14 questions with
    no effect anywhere still give a "better" or "worse" about half the time. Family-wise (Bonferroni),
    each interval is at 1 - (1 - confidence) / comparisons, so the chance of any false verdict in the
    whole report stays below 1 - confidence.
    """
    return 1.0 - (1.0 - confidence) / max(comparisons, 1) if familywise else confidence


def _pairs(variants: dict[str, Variant]) -> list[tuple[str, str]]:
    """(shaped variant, its baseline) for every shaped variant whose algorithm has a baseline run."""
    return [(n, f"{v.algo}-{BASELINE}") for n, v in variants.items()
            if v.shaping != BASELINE and f"{v.algo}-{BASELINE}" in variants]


def summarise(cfg: DictConfig, runs: list[SeedRun]) -> Summary:
    r = cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    variants = _variants(cfg, runs)
    groups = measure_groups(runs)
    pairs = _pairs(variants)
    count = len(pairs) * sum(len(ms) for ms in groups.values())
    level = verdict_level(conf, count, bool(r.verdict.familywise))
    scores, comparisons = [], []
    for group, measures in groups.items():
        for m in measures:
            values = {n: np.array([m.per_seed(r, group) for r in v.runs]) for n, v in variants.items()}
            aggs = {n: stats.aggregate(x, reps, conf, seed, n, group, m.key) for n, x in values.items()}
            scores.append(Scores(group, m, values, aggs))
            for n, base in pairs:
                v = variants[n]
                imp = stats.improvement(values[n], values[base], m.higher_is_better, int(r.verdict.reps),
                                        level, seed, n, base, group, m.key)
                seeds = (len(values[n]), len(values[base]))
                enough = stats.resolvable(*seeds, level)
                comparisons.append(Comparison(
                    v.algo, v.shaping, group, m, imp, stats.verdict(imp.ci) if enough else stats.VERDICT_NONE,
                    seeds, aggs[n].iqm - aggs[base].iqm, enough,
                ))
    return Summary(variants, groups, scores, comparisons, runs[0].span, level)
