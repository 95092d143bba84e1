"""pipeline.report.stats: rliable's numbers against direct computations and on synthetic per-seed data whose
answer is known (the verdicts: test_report_hypotheses.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import trim_mean

from pipeline.report import stats

REPS = 500
CONF = 0.95
SEEDS = 10


def _p(x, y, higher_is_better=True) -> float:
    return stats.improvement(np.asarray(x), np.asarray(y), higher_is_better, REPS, CONF, 0, "test").p


def test_iqm_and_mean_match_a_hand_computation():
    scores = np.array([0.9, 0.1, 0.5, 0.3, 0.7, 0.2, 0.8, 0.4])
    agg = stats.aggregate(scores, REPS, CONF, 0, "iqm")
    # 8 seeds, 25% cut at each end: drop the 2 lowest (0.1, 0.2) and the 2 highest (0.8, 0.9)
    assert agg.iqm == pytest.approx((0.3 + 0.4 + 0.5 + 0.7) / 4)
    assert agg.iqm == pytest.approx(trim_mean(scores, 0.25))
    assert agg.mean == pytest.approx(scores.mean())
    # a percentile CI over resamples of these seeds lies within their range and holds the estimate
    for lo, hi, point in ((*agg.iqm_ci, agg.iqm), (*agg.mean_ci, agg.mean)):
        assert scores.min() <= lo <= point <= hi <= scores.max()
    # one seed gives no interval
    assert stats.aggregate(np.array([0.4]), REPS, CONF, 0, "one").iqm_ci is None


def test_probability_of_improvement_is_the_mann_whitney_pair_count():
    x, y = np.array([0.3, 0.5, 0.5, 0.9]), np.array([0.2, 0.5, 0.6])
    # pairs x > y count 1, ties 1/2: 0.3 > 0.2; 0.5 > 0.2, tie 0.5; twice; 0.9 beats all three
    wins = sum(1.0 if a > b else 0.5 if a == b else 0.0 for a in x for b in y)
    assert wins == 1 + 2 * 1.5 + 3
    imp = stats.improvement(x, y, True, REPS, CONF, 0, "poi")
    assert imp.p == pytest.approx(wins / (len(x) * len(y)))
    # lower is better: P(x < y), the complement here
    assert stats.improvement(x, y, False, REPS, CONF, 0, "poi").p == pytest.approx(1 - wins / 12)


def test_improvement_on_synthetic_seeds_with_a_known_answer():
    rng = np.random.default_rng(0)
    base = rng.normal(0.5, 0.05, SEEDS)
    # a clear improvement and a clear degradation: every shaped seed 0.3 above (below) every unshaped one
    assert _p(base + 0.3, base) == 1.0 and _p(base - 0.3, base) == 0.0
    # lower is better (collision rate): fewer collisions with shaping is better
    assert _p(base - 0.3, base, higher_is_better=False) == 1.0
    # the same seeds in another order: P = 0.5 exactly
    assert stats.improvement(base[::-1], base, True, REPS, CONF, 0, "perm").p == pytest.approx(0.5)


def test_all_tied_seeds_give_one_half():
    ones = np.ones(SEEDS)
    imp = stats.improvement(ones, ones, True, REPS, CONF, 0, "tied")
    assert (imp.p, imp.ci) == (0.5, (0.5, 0.5))
    # tied but unequal seed counts go through scipy's Mann-Whitney: still one half
    imp = stats.improvement(ones, ones[:7], False, REPS, CONF, 0, "tied")
    assert imp.p == 0.5
    agg = stats.aggregate(ones, REPS, CONF, 0, "tied")
    assert (agg.iqm, agg.iqm_ci, agg.mean_ci) == (1.0, (1.0, 1.0), (1.0, 1.0))


def test_one_seed_on_a_side_gives_no_interval():
    imp = stats.improvement(np.array([1.0]), np.array([0.0, 0.1]), True, REPS, CONF, 0, "one")
    assert imp.p == 1.0 and imp.ci is None


def test_intervals_are_seeded_per_quantity_and_leave_numpy_alone():
    x, y = np.linspace(0.4, 0.6, SEEDS), np.linspace(0.45, 0.65, SEEDS)
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = stats.improvement(x, y, True, REPS, CONF, 7, "a", "b")
    assert (np.random.get_state()[1] == before).all()
    assert stats.improvement(x, y, True, REPS, CONF, 7, "a", "b") == first
    assert stats.aggregate(x, REPS, CONF, 7, "a") == stats.aggregate(x, REPS, CONF, 7, "a")


def test_clopper_pearson_hand_computed():
    # k = 0 of n: the upper end solves (1 - p)^n = 2.5%, p = 1 - 0.025^(1/10) = 0.30850 for n = 10; symmetric at k = n
    assert stats.clopper_pearson(0, 10, 0.95) == (0.0, pytest.approx(1 - 0.025 ** 0.1, abs=1e-12))
    assert stats.clopper_pearson(10, 10, 0.95) == (pytest.approx(0.025 ** 0.1, abs=1e-12), 1.0)
    # 1 of 2: P(X >= 1 | p) = 1 - (1 - p)^2 = 2.5% at the lower end, P(X <= 1 | p) = 1 - p^2 = 2.5% at the upper
    low, high = stats.clopper_pearson(1, 2, 0.95)
    assert low == pytest.approx(1 - 0.975 ** 0.5, abs=1e-12) and high == pytest.approx(0.975 ** 0.5, abs=1e-12)
    # the README's AdaStop family-wise rate: 130 of 2,500 false verdicts, 5.2% [4.4%, 6.1%]
    low, high = stats.clopper_pearson(130, 2500, 0.95)
    assert (round(100 * low, 1), round(100 * high, 1)) == (4.4, 6.1)


# --- issue 33: seeds that fail ----------------------------------------------------------------------------------

def test_clopper_pearson_and_the_order_statistic_tolerance_interval_by_hand():
    from pipeline.report import failing as f

    # 0 of 10: the upper end solves (1 - p)^10 = 0.025, p = 1 - 0.025^(1/10) = 0.30850
    assert stats.clopper_pearson(0, 10, 0.95) == (0.0, pytest.approx(1 - 0.025 ** 0.1))
    # 10 of 10 mirrors it; 3 of 10: lower end solves P(X >= 3 | p) = 0.025, upper P(X <= 3 | p) = 0.025
    assert stats.clopper_pearson(10, 10, 0.95) == (pytest.approx(0.025 ** 0.1), 1.0)
    lo, hi = stats.clopper_pearson(3, 10, 0.95)
    assert sum(math.comb(10, j) * lo**j * (1 - lo) ** (10 - j) for j in range(3, 11)) == pytest.approx(0.025)
    assert sum(math.comb(10, j) * hi**j * (1 - hi) ** (10 - j) for j in range(0, 4)) == pytest.approx(0.025)
    # [min, max] of n seeds covers Beta(n - 1, 2): P(C >= q) = 1 - (n q^(n-1) - (n - 1) q^n)
    for n in (10, 20, 45, 46):
        assert f.coverage_confidence(n, 1, 0.9) == pytest.approx(1 - (n * 0.9 ** (n - 1) - (n - 1) * 0.9**n))
    assert f.coverage_confidence(45, 1, 0.9) < 0.95 < f.coverage_confidence(46, 1, 0.9)
    assert f.seeds_for(0.9, 0.95) == 46  # Wilks' two-sided 90% / 95%
    x = np.linspace(0.0, 1.0, 10)  # 10 seeds: [min, max] with 26.4% confidence only
    r = f.failing(x, 0.8, True, 0.9, 0.95, 0.95)
    assert (r.failed, r.seeds, r.reached) == (8, 10, False) and r.tolerance == (0.0, 1.0)
    assert r.achieved == pytest.approx(1 - (10 * 0.9**9 - 9 * 0.9**10))
    # 100 seeds reach 95% at a narrower pair: the largest r with P(Beta(101 - 2r, 2r) >= 0.9) >= 0.95
    r = f.failing(np.arange(100.0), 50, True, 0.9, 0.95, 0.95)
    assert r.reached and r.failed == 50 and r.tolerance == (1.0, 98.0)  # X_(2), X_(99)
    assert f.coverage_confidence(100, 2, 0.9) >= 0.95 > f.coverage_confidence(100, 3, 0.9)
    # a lower-is-better measure fails above the threshold
    assert f.failing(np.array([0.1, 0.5, 0.9]), 0.4, False, 0.9, 0.95, 0.95).failed == 2
