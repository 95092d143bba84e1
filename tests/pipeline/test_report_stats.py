"""pipeline.report.stats: rliable's numbers against direct computations, and the verdict rule on
synthetic per-seed data whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import trim_mean

from pipeline.report import stats

REPS = 500
CONF = 0.95
SEEDS = 10


def _verdict(x, y, higher_is_better=True) -> str:
    imp = stats.improvement(np.asarray(x), np.asarray(y), higher_is_better, REPS, CONF, 0, "test")
    return stats.verdict(imp.ci)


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


def test_verdict_rule_on_its_bounds():
    cis = ((0.6, 0.9), (0.1, 0.4), (0.3, 0.7), (0.5, 0.9), (0.1, 0.5), None)
    assert [stats.verdict(ci) for ci in cis] == [
        "shaping better", "shaping worse", "no difference shown", "no difference shown",
        "no difference shown", "no difference shown",
    ]


def test_verdicts_on_synthetic_seeds_with_a_known_answer():
    rng = np.random.default_rng(0)
    base = rng.normal(0.5, 0.05, SEEDS)
    # a clear improvement and a clear degradation: every shaped seed 0.3 above (below) every unshaped one
    assert _verdict(base + 0.3, base) == "shaping better"
    assert _verdict(base - 0.3, base) == "shaping worse"
    # lower is better (collision rate): fewer collisions with shaping is better
    assert _verdict(base - 0.3, base, higher_is_better=False) == "shaping better"
    # a null effect: two draws from one distribution
    assert _verdict(rng.normal(0.5, 0.05, SEEDS), rng.normal(0.5, 0.05, SEEDS)) == "no difference shown"
    # the same seeds in another order: P = 0.5 exactly
    assert stats.improvement(base[::-1], base, True, REPS, CONF, 0, "perm").p == pytest.approx(0.5)


def test_all_tied_seeds_show_no_difference():
    ones = np.ones(SEEDS)
    imp = stats.improvement(ones, ones, True, REPS, CONF, 0, "tied")
    assert (imp.p, imp.ci, stats.verdict(imp.ci)) == (0.5, (0.5, 0.5), "no difference shown")
    # tied but unequal seed counts go through scipy's Mann-Whitney: still one half
    imp = stats.improvement(ones, ones[:7], False, REPS, CONF, 0, "tied")
    assert imp.p == 0.5 and stats.verdict(imp.ci) == "no difference shown"
    agg = stats.aggregate(ones, REPS, CONF, 0, "tied")
    assert (agg.iqm, agg.iqm_ci, agg.mean_ci) == (1.0, (1.0, 1.0), (1.0, 1.0))


def test_one_seed_on_a_side_gives_no_interval_and_no_claim():
    imp = stats.improvement(np.array([1.0]), np.array([0.0, 0.1]), True, REPS, CONF, 0, "one")
    assert imp.p == 1.0 and imp.ci is None and stats.verdict(imp.ci) == "no difference shown"


def test_intervals_are_seeded_per_quantity_and_leave_numpy_alone():
    x, y = np.linspace(0.4, 0.6, SEEDS), np.linspace(0.45, 0.65, SEEDS)
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = stats.improvement(x, y, True, REPS, CONF, 7, "a", "b")
    assert (np.random.get_state()[1] == before).all()
    assert stats.improvement(x, y, True, REPS, CONF, 7, "a", "b") == first
    assert stats.aggregate(x, REPS, CONF, 7, "a") == stats.aggregate(x, REPS, CONF, 7, "a")


def test_familywise_verdict_level_hand_computed():
    from pipeline.report.summary import verdict_level

    # 2 algorithms x 7 measures at 95%: each interval at 1 - 0.05 / 14
    assert verdict_level(0.95, 14, True) == pytest.approx(0.99642857142857)
    assert verdict_level(0.95, 14, False) == 0.95
    assert verdict_level(0.95, 1, True) == pytest.approx(0.95)


def test_familywise_intervals_are_wider_and_claim_less():
    # a moderate effect: 8 of 10 shaped seeds above every unshaped one, 2 among them
    x = np.array([0.9, 0.91, 0.92, 0.93, 0.94, 0.95, 0.96, 0.97, 0.5, 0.55])
    y = np.array([0.5, 0.52, 0.54, 0.56, 0.58, 0.6, 0.62, 0.64, 0.66, 0.68])
    single = stats.improvement(x, y, True, 4000, 0.95, 0, "t")
    family = stats.improvement(x, y, True, 4000, 1 - 0.05 / 14, 0, "t")
    assert single.p == family.p
    assert family.ci[0] < single.ci[0] and family.ci[1] >= single.ci[1]


def test_too_few_seeds_for_the_level_give_no_verdict_by_hand():
    # full separation is 1 of C(n_x + n_y, n_x) orderings: 3 vs 3 -> 1/20, 10 vs 10 -> 1/184756
    assert stats.smallest_p(3, 3) == pytest.approx(1 / 20) and stats.smallest_p(10, 10) == pytest.approx(1 / 184756)
    assert stats.smallest_p(1, 4) == pytest.approx(1 / 5)
    # a verdict needs smallest_p <= (1 - level) / 2: 3 vs 3 reaches 90% (0.05) but not 95% (0.025); 4 vs 4 (1/70)
    # reaches 95%; the report's family-wise 99.64% needs C(n + n, n) >= 556: 6 vs 6 (924), not 5 vs 5 (252)
    assert stats.resolvable(3, 3, 0.90) and not stats.resolvable(3, 3, 0.95)
    assert stats.resolvable(4, 4, 0.95)
    level = 1 - 0.05 / 14
    assert stats.resolvable(6, 6, level) and not stats.resolvable(5, 5, level)
