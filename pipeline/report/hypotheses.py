"""Verdicts that decide: exact rank tests over seeds, equivalence within a declared margin (TOST), Holm's
step-down over a family of questions, and the seeds an undecided question would need.

A question is one (algorithm, shaping, measure): the shaped variant's per-seed values x against the baseline's y,
oriented so that higher is better. It holds two hypotheses, and at most one of them can be true:
- "no difference" (x and y from one distribution), tested by the two-sided exact permutation test of the
  Mann-Whitney U, the statistic behind rliable's P(improvement) = U / (n_x n_y) (ties count one half, through
  mid-ranks); rejecting it reads "shaping better" or "shaping worse", by the side it fell on;
- "not equivalent" (the shaped - unshaped shift lies outside (-margin, +margin)), tested by two one-sided rank
  tests of x -/+ margin against y (TOST, Schuirmann 1987, on the location-shift model the U test's
  Hodges-Lehmann interval rests on); rejecting it reads "equivalent within +-margin".
Where neither is rejected the question is "inconclusive", and `seeds_needed` says how many seeds a side would
give it 80% power at the effect observed.

Every p-value is exact (the permutation distribution of the mid-rank sum, counted by dynamic programming) up to
EXACT_MAX seeds in all; beyond that, and in the power simulations, the normal approximation with the tie
correction and a continuity correction.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

BETTER, WORSE, EQUIVALENT, INCONCLUSIVE = "shaping better", "shaping worse", "equivalent", "inconclusive"
VERDICTS = (BETTER, WORSE, EQUIVALENT, INCONCLUSIVE)

# pooled seeds up to which p-values are exact: the counting table is (n + 1) x (2 * N (N + 1) / 2) floats
EXACT_MAX = 100
# digits kept when a margin shifts the values: 0.97 + 0.03 must tie with 1.0, not exceed it by float error
ROUND = 9


def _ranks2(z: np.ndarray) -> np.ndarray:
    """Twice the mid-ranks of the pooled values: integers, so rank sums can index a table."""
    return np.rint(2 * sps.rankdata(z)).astype(np.int64)


def _null_counts(ranks2: np.ndarray, n: int) -> np.ndarray:
    """Under no difference every n of the N pooled seeds are equally likely to be x's: the number of n-subsets
    of `ranks2` with each (doubled) rank sum 0..sum(ranks2), by the product of (1 + z t^r) over the items."""
    total = int(ranks2.sum())
    counts = np.zeros((n + 1, total + 1))
    counts[0, 0] = 1.0
    for r in ranks2:
        counts[1:, r:] = counts[1:, r:] + counts[:-1, : total + 1 - r]
    return counts[n]


def rank_pvalues(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """One-sided p-values of the Mann-Whitney test of x against y: (P(U >= u), P(U <= u)) under no difference,
    the first small where x tends to exceed y. Exact up to EXACT_MAX seeds in all."""
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError(f"rank tests need finite per-seed values, got {x.tolist()} and {y.tolist()}")
    n, big_n = len(x), len(x) + len(y)
    if big_n > EXACT_MAX:
        g, l = normal_pvalues(x[None], y[None])
        return float(g[0]), float(l[0])
    r2 = _ranks2(np.concatenate([x, y]))
    t = int(r2[:n].sum())
    counts = _null_counts(r2, n)
    whole = counts.sum()
    return float(counts[t:].sum() / whole), float(counts[: t + 1].sum() / whole)


def normal_pvalues(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """rank_pvalues for a batch, x [B, n] against y [B, m], by the normal approximation of the mid-rank sum:
    variance n m / 12 ((N + 1) - sum(t^3 - t) / (N (N - 1))) over tie groups of size t, continuity 1/2."""
    n, m = x.shape[1], y.shape[1]
    big_n = n + m
    z = np.concatenate([x, y], axis=1)
    ranks = sps.rankdata(z, axis=1)
    # each element of a tie group of size t adds t^2 - 1, so a group adds t^3 - t
    tie = sps.rankdata(z, "max", axis=1) - sps.rankdata(z, "min", axis=1) + 1
    var = n * m / 12.0 * ((big_n + 1) - (tie**2 - 1).sum(axis=1) / (big_n * (big_n - 1)))
    sd = np.sqrt(np.maximum(var, 0.0))
    t = ranks[:, :n].sum(axis=1) - n * (big_n + 1) / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        greater = np.where(sd > 0, sps.norm.sf((t - 0.5) / sd), 1.0)
        less = np.where(sd > 0, sps.norm.cdf((t + 0.5) / sd), 1.0)
    return greater, less


def two_sided(greater, less):
    """The two-sided p-value from both one-sided ones: floats, or arrays of a batch."""
    return np.minimum(1.0, 2.0 * np.minimum(greater, less))


def _tost(pvalues, x: np.ndarray, y: np.ndarray, margin: float):
    """The larger of the one-sided tests of shift > -margin (x + margin against y) and shift < +margin (x - margin
    against y), by `pvalues` (rank_pvalues for one study, normal_pvalues for a batch)."""
    y = np.round(np.asarray(y, float), ROUND)
    return np.maximum(pvalues(np.round(x + margin, ROUND), y)[0], pvalues(np.round(x - margin, ROUND), y)[1])


def tost_p(x: np.ndarray, y: np.ndarray, margin: float) -> float:
    """p-value of "not equivalent" (both one-sided rank tests at the margins, exact); 1 where no margin is
    declared."""
    if not margin > 0:
        return 1.0
    return float(_tost(rank_pvalues, np.asarray(x, float), y, margin))


def shift_ci(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[float, float]:
    """The Hodges-Lehmann interval of the shift x - y at level 1 - 2 alpha: the shifts d that neither one-sided
    rank test of x - d against y rejects at alpha. It changes only at the pairwise differences x_i - y_j, so the
    tests are run between them. The ends are those differences (where a test stops rejecting; a tie at the end is
    itself rejected), so equivalence at alpha means this interval lies inside [-margin, margin], its ends at most
    touching the margin."""
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    cuts = np.unique(np.round(x[:, None] - y[None, :], ROUND))
    # one probe inside each open interval the cuts leave, the two unbounded ones included
    probes = np.concatenate([[cuts[0] - 1.0], (cuts[:-1] + cuts[1:]) / 2, [cuts[-1] + 1.0]])

    def kept_below(d: float) -> bool:  # shift <= d not rejected
        return rank_pvalues(x - d, y)[0] > alpha

    def kept_above(d: float) -> bool:  # shift >= d not rejected
        return rank_pvalues(x - d, y)[1] > alpha

    # kept_below is false then true along the probes, kept_above true then false: binary searches
    lo, hi = 0, len(probes) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if kept_below(probes[mid]) else (mid + 1, hi)
    first = lo
    lo, hi = 0, len(probes) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if kept_above(probes[mid]) else (lo, mid - 1)
    last = lo
    low = float(cuts[first - 1]) if first > 0 else -math.inf
    high = float(cuts[last]) if last < len(cuts) else math.inf
    return low, high


def holm(pvalues: Sequence[float], questions: Sequence[Hashable] | None = None) -> np.ndarray:
    """Holm's step-down adjusted p-values: a hypothesis is rejected at family-wise level alpha where its adjusted
    p-value is <= alpha, and the chance of rejecting any true one stays below alpha.

    Step j (p-values in ascending order) multiplies p_(j) by the largest number of hypotheses that can still be
    true once the j - 1 smaller ones are rejected: m - j + 1 for m unrelated hypotheses (Holm 1979). Where
    `questions` groups hypotheses of which at most one can be true (a question's "no difference" and "not
    equivalent"), that number is the count of questions with a hypothesis among the remaining ones (Shaffer
    1986), so a question's two hypotheses cost one share of alpha, not two."""
    p = np.asarray(pvalues, float)
    q = list(range(len(p))) if questions is None else list(questions)
    order = np.argsort(p, kind="stable")
    adjusted = np.empty_like(p)
    running = 0.0
    for j, i in enumerate(order):
        open_questions = len({q[k] for k in order[j:]})
        running = max(running, min(1.0, open_questions * p[i]))
        adjusted[i] = running
    return adjusted


@dataclass(frozen=True)
class Test:
    """One question's raw tests (before the family's adjustment)."""

    p_better: float
    """One-sided: P(U >= u), small where the shaped seeds tend to do better."""
    p_worse: float
    p_difference: float
    """Two-sided: 2 min(p_better, p_worse)."""
    p_equivalence: float
    """TOST within the margin; 1 without one."""
    mean_diff: float
    """Mean over shaped seeds minus mean over unshaped seeds, in the measure's own orientation."""
    median_diff: float
    """Median over shaped seeds minus median over unshaped seeds, in the measure's own orientation."""
    p_mean: float
    """Two-sided permutation test of the mean difference (mean_permutation_p): beside the rank test, descriptive."""


def test(x: np.ndarray, y: np.ndarray, higher_is_better: bool, margin: float) -> Test:
    """Both tests of shaped seeds x against baseline seeds y; a lower-is-better measure is negated first."""
    sign = 1.0 if higher_is_better else -1.0
    sx, sy = sign * np.asarray(x, float), sign * np.asarray(y, float)
    g, l = rank_pvalues(sx, sy)
    return Test(g, l, float(two_sided(g, l)), tost_p(sx, sy, margin), float(np.mean(x) - np.mean(y)),
                float(np.median(x) - np.median(y)), mean_permutation_p(sx, sy))


# relabellings up to which the mean-difference test enumerates every one (10 vs 10 seeds: C(20, 10) = 184756)
PERMUTATIONS_EXACT = 200_000
PERMUTATIONS_SAMPLED = 100_000


def mean_permutation_p(x: np.ndarray, y: np.ndarray, seed: int = 0) -> float:
    """Two-sided permutation p-value of the difference of means: the share of relabellings of the pooled seeds into
    groups of len(x) and len(y) whose |mean difference| is at least the observed one. Exact (every relabelling) up
    to PERMUTATIONS_EXACT of them; beyond, PERMUTATIONS_SAMPLED random ones from a generator seeded by `seed`,
    counting the observed one: (1 + hits) / (1 + draws)."""
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    z, n = np.concatenate([x, y]), len(x)
    total = z.sum()

    def diffs(sums: np.ndarray) -> np.ndarray:  # mean of the x group - mean of the y group, from the x sums
        return np.round(sums / n - (total - sums) / len(y), ROUND)

    observed = abs(diffs(np.array([x.sum()]))[0])
    if math.comb(len(z), n) <= PERMUTATIONS_EXACT:
        picks = np.array(list(itertools.combinations(range(len(z)), n)))
        return float(np.mean(np.abs(diffs(z[picks].sum(axis=1))) >= observed))
    rng = np.random.default_rng(seed)
    sums = np.array([rng.permutation(z)[:n].sum() for _ in range(PERMUTATIONS_SAMPLED)])
    return float((1 + np.sum(np.abs(diffs(sums)) >= observed)) / (1 + PERMUTATIONS_SAMPLED))


def decide(t: Test, adj_difference: float, adj_equivalence: float, alpha: float) -> str:
    """The verdict from the family-adjusted p-values: a difference first (its side gives better or worse), then
    equivalence, else inconclusive."""
    if adj_difference <= alpha:
        return BETTER if t.p_better < t.p_worse else WORSE
    if adj_equivalence <= alpha:
        return EQUIVALENT
    return INCONCLUSIVE


def family(tests: Sequence[Test], alpha: float) -> list[tuple[str, float, float]]:
    """Verdicts of one family of questions at family-wise level alpha: (verdict, adjusted p of the difference,
    adjusted p of the equivalence) per question, in order. Each question's verdict depends only on this family."""
    p = [t.p_difference for t in tests] + [t.p_equivalence for t in tests]
    adj = holm(p, questions=list(range(len(tests))) * 2)
    k = len(tests)
    return [(decide(t, adj[i], adj[k + i], alpha), float(adj[i]), float(adj[k + i])) for i, t in enumerate(tests)]


def _draw(v: np.ndarray, n: int, sims: int, rng: np.random.Generator, resample: bool) -> np.ndarray:
    """sims studies of n seeds drawn with replacement from the observed seeds v; with `resample`, each study draws
    from its own bootstrap resample of v (a population as uncertain as the effect the seeds estimate)."""
    if not resample:
        return v[rng.integers(0, len(v), (sims, n))]
    population = rng.integers(0, len(v), (sims, len(v)))
    return v[np.take_along_axis(population, rng.integers(0, len(v), (sims, n)), axis=1)]


def power(x: np.ndarray, y: np.ndarray, higher_is_better: bool, margin: float, alpha: float, n: int, sims: int,
          rng: np.random.Generator, assurance: bool = False) -> float:
    """Share of simulated studies with n seeds a side, drawn with replacement from the observed seeds, that decide
    the question at level alpha the way the observed effect leans: a difference on its side, or equivalence. This is
    power at the observed effect (plug-in); with `assurance`, each study first resamples the observed seeds of both
    arms, so the effect itself varies as its estimate does (assurance: power averaged over the effect's
    uncertainty)."""
    sign = 1.0 if higher_is_better else -1.0
    sx, sy = sign * np.asarray(x, float), sign * np.asarray(y, float)
    lean_better = float(np.mean(sx)) >= float(np.mean(sy))
    bx = _draw(sx, n, sims, rng, assurance)
    by = np.round(_draw(sy, n, sims, rng, assurance), ROUND)
    g, l = normal_pvalues(bx, by)
    diff = two_sided(g, l) <= alpha
    side = (g < l) if lean_better else (l < g)
    decided = diff & side
    if margin > 0:
        decided |= (_tost(normal_pvalues, bx, by, margin) <= alpha) & ~diff
    return float(decided.mean())


def seeds_needed(x: np.ndarray, y: np.ndarray, higher_is_better: bool, margin: float, alpha: float,
                 grid: Sequence[int], target: float, sims: int, seed: int, assurance: bool = False) -> int | None:
    """The smallest seed count a side in `grid` whose simulated power (see `power`; its assurance with `assurance`)
    reaches `target`; None if none does. Each count draws from its own generator seeded by (seed, count) (and 1 for
    assurance): the answer does not depend on the grid."""
    for n in grid:
        rng = np.random.default_rng([seed, n, 1] if assurance else [seed, n])
        if power(x, y, higher_is_better, margin, alpha, n, sims, rng, assurance) >= target:
            return int(n)
    return None
