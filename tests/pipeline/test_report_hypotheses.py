"""pipeline.report.hypotheses: exact rank tests, TOST, Holm and the four verdicts, against hand computations; and
the report's families: a primary verdict never moves when a secondary measure joins or leaves."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from pipeline.report import hypotheses as h


def test_exact_rank_pvalues_hand_computed():
    # 3 vs 3 fully separated: one of C(6, 3) = 20 equally likely orderings
    assert h.rank_pvalues([1, 2, 3], [4, 5, 6]) == pytest.approx((1.0, 1 / 20))
    # 2 vs 2: x holds the two largest, 1 of C(4, 2) = 6
    assert h.rank_pvalues([3, 4], [1, 2]) == pytest.approx((1 / 6, 1.0))
    # ties: pooled [1, 1, 1, 2] has mid-ranks 2, 2, 2, 4; x = [1, 1] sums 4. Of the 6 pairs of ranks, 3 sum to 4
    # (two of the 2s) and 3 to 6 (a 2 with the 4): P(T >= 4) = 1, P(T <= 4) = 1/2
    assert h.rank_pvalues([1, 1], [1, 2]) == pytest.approx((1.0, 0.5))


def test_exact_rank_pvalues_match_a_full_permutation_test_with_ties():
    rng = np.random.default_rng(1)
    x, y = np.round(rng.uniform(0.8, 1.0, 7), 2), np.round(rng.uniform(0.75, 1.0, 6), 2)
    x[:2] = y[:2]  # ties across the groups too

    def u(a, b, axis):
        return sps.mannwhitneyu(a, b, axis=axis).statistic

    for side, i in (("greater", 0), ("less", 1)):
        ref = sps.permutation_test((x, y), u, permutation_type="independent", alternative=side,
                                   n_resamples=np.inf, vectorized=True, axis=0).pvalue
        assert h.rank_pvalues(x, y)[i] == pytest.approx(ref, rel=1e-9)


def test_normal_approximation_is_close_to_the_exact_test_at_30_seeds():
    rng = np.random.default_rng(2)
    x, y = np.round(rng.beta(8, 1, 30), 2), np.round(rng.beta(6, 1, 30), 2)
    exact = h.rank_pvalues(x, y)
    g, l = h.normal_pvalues(x[None], y[None])
    assert abs(g[0] - exact[0]) < 0.01 and abs(l[0] - exact[1]) < 0.01


def test_holm_hand_computed():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1, running maximum: 0.02, 0.03, 0.06, 0.06
    adj = h.holm([0.01, 0.04, 0.03, 0.005])
    assert adj.tolist() == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert (adj <= 0.05).tolist() == [True, False, False, True]


def test_holm_counts_questions_whose_two_hypotheses_cannot_both_be_true():
    # hypotheses of questions 0, 1, 0, 1 (difference, difference, equivalence, equivalence); ascending
    # 0.02 (q0) x 2 questions open = 0.04; 0.03 (q1) x 2 = 0.06; 0.5 (q1) x 2 -> 1; 0.9 (q0) x 1, running max 1
    adj = h.holm([0.02, 0.5, 0.9, 0.03], questions=[0, 1, 0, 1])
    assert adj.tolist() == pytest.approx([0.04, 1.0, 1.0, 0.06])
    # without the grouping (4 hypotheses) the first costs 4 shares: 0.08, not rejected at 5%
    assert h.holm([0.02, 0.5, 0.9, 0.03])[0] == pytest.approx(0.08)


def test_tost_and_shift_interval_hand_computed():
    x, y = np.array([0.95, 0.96, 0.97]), np.array([0.96, 0.97, 0.98])
    # margin 5 pp: x + 0.05 lies above every y, x - 0.05 below every y; each one-sided p is 1/20
    assert h.tost_p(x, y, 0.05) == pytest.approx(1 / 20)
    # margin 1 pp: x + 0.01 equals y, far from showing a shift above -1 pp
    assert h.tost_p(x, y, 0.01) > 0.5
    assert h.tost_p(x, y, 0.0) == 1.0  # no margin: never equivalent
    # the pairwise differences x_i - y_j run -0.03 .. +0.01; at alpha = 1/20 only the full separations reject, so
    # the shifts kept are [min, max] of them
    lo, hi = h.shift_ci(x, y, 1 / 20)
    assert (lo, hi) == pytest.approx((-0.03, 0.01))
    # at a stricter level 3 vs 3 rejects nothing: the interval is unbounded
    assert h.shift_ci(x, y, 0.01) == (-math.inf, math.inf)


def test_four_verdicts_on_seeds_with_a_known_answer():
    rng = np.random.default_rng(0)
    base = rng.normal(0.6, 0.05, 10)
    tight = 0.97 + rng.uniform(-0.004, 0.004, 10)
    tests = [
        h.test(base + 0.3, base, True, 0.03),                          # every shaped seed far above
        h.test(base - 0.3, base, True, 0.03),                          # far below
        h.test(tight, tight[::-1] + 0.001, True, 0.03),                # the same within 0.5 pp, margin 3 pp
        h.test(base[:3] + 0.01, base[3:6], True, 0.03),                # 3 vs 3, spread: no answer
        h.test(base + 0.3, base, False, 0.03),                         # lower is better: higher is worse
    ]
    verdicts = [v for v, _, _ in h.family(tests, 0.05)]
    assert verdicts == [h.BETTER, h.WORSE, h.EQUIVALENT, h.INCONCLUSIVE, h.WORSE]
    # a precise small effect: every shaped seed 1.2 pp above, within a spread of 0.4 pp: different, and within the
    # 3 pp margin too; the verdict is the difference (the report adds "by less than" the margin)
    small = h.test(tight + 0.012, tight[::-1], True, 0.03)
    (verdict, adj_d, adj_e), = h.family([small], 0.05)
    assert verdict == h.BETTER and adj_d <= 0.05 and adj_e <= 0.05
    # one question alone in its family: its adjusted p-values are its raw ones
    (_, adj_d, adj_e), = h.family(tests[:1], 0.05)
    assert adj_d == pytest.approx(tests[0].p_difference) and adj_e == pytest.approx(tests[0].p_equivalence)


def test_seeds_needed_grows_as_the_effect_shrinks():
    rng = np.random.default_rng(3)
    y = np.clip(rng.normal(0.85, 0.1, 10), 0, 1)
    grid = [5, 10, 20, 40, 80]
    big = h.seeds_needed(y + 0.2, y, True, 0.03, 0.025, grid, 0.8, 200, 0)
    small = h.seeds_needed(y + 0.1, y, True, 0.03, 0.025, grid, 0.8, 200, 0)
    assert big is not None and small is not None and big < small
    # the same inputs give the same answer (a generator per count)
    assert h.seeds_needed(y + 0.1, y, True, 0.03, 0.025, grid, 0.8, 200, 0) == small
    # spread seeds, no effect and a margin far inside their spread: no count in the grid decides it
    wide = rng.uniform(0.0, 1.0, 10)
    assert h.seeds_needed(wide, wide[::-1], True, 0.001, 0.025, [5, 10], 0.8, 200, 0) is None


def test_a_primary_verdict_does_not_move_when_a_secondary_measure_joins(tmp_path, monkeypatch):
    from pipeline.report import summary as summary_mod
    from pipeline.report import verdicts
    from pipeline.report.inputs import load
    from pipeline.report.measures import MEASURES, Measure, _eval, _pp, _rate
    from tests.pipeline.test_report import fake_runs, make_cfg

    from pipeline import report

    cfg = make_cfg(tmp_path, "report.verdict.power.sims=20")
    fake_runs(cfg)
    spec = report.spec(cfg)
    runs = load(cfg, spec.cells)

    def primaries(measures):
        monkeypatch.setattr(summary_mod, "MEASURES", measures)
        s = verdicts.decide(cfg, summary_mod.summarise(cfg, spec, runs))
        return [(c.question.subject, c.verdict, c.p_difference_adj, c.p_equivalence_adj, c.seeds_needed)
                for c in s.comparisons if c.family == summary_mod.PRIMARY], len(s.comparisons)

    timeout = Measure("timeout_rate", "timeout rate", False, _rate, _pp, _eval("timeout_rate"), "eval", (0.0, 1.0))
    without_spl = tuple(m for m in MEASURES if m.key != "spl")
    base, n = primaries(MEASURES)
    more, n_more = primaries((*MEASURES, timeout))
    fewer, n_fewer = primaries(without_spl)
    assert n_more == n + 4 and n_fewer == n - 4  # 2 algorithms x 2 start modes per eval measure
    assert base == more == fewer and len(base) == 2


# --- issue 33: the mean-difference permutation test beside the rank test ----------------------------------------

def test_mean_permutation_p_by_hand_and_where_it_disagrees_with_the_rank_test():
    from pipeline.report import tables
    from pipeline.report.arms import Question
    from pipeline.report.measures import measure
    from pipeline.report.stats import Improvement
    from pipeline.report.summary import Comparison

    # 3 vs 3, fully separated: of the C(6, 3) = 20 relabellings only the observed one and its mirror reach |3|
    assert h.mean_permutation_p([1, 2, 3], [4, 5, 6]) == pytest.approx(2 / 20)
    # x = [0, 0, 12] against y = [1, 2, 3]: |mean difference| = |4 - 2| = 2, i.e. |2 sum - 18| / 3 >= 2 for an x
    # sum <= 6 or >= 12: without the 12, the sums 1 {0,0,1}, 2, 3, 3 {0,1,2} x2, 4 x2, 5 x2, 6 {1,2,3}: 10 subsets;
    # with it, 12..17: the other 10 -- every split is as extreme, p = 1
    assert h.mean_permutation_p([0, 0, 12], [1, 2, 3]) == 1.0
    z = [0, 0, 12, 1, 2, 3]
    splits = list(itertools.combinations(range(6), 3))
    hits = sum(abs(sum(z[i] for i in s) / 3 - (18 - sum(z[i] for i in s)) / 3) >= 2 - 1e-12 for s in splits)
    assert h.mean_permutation_p([0, 0, 12], [1, 2, 3]) == pytest.approx(hits / 20)
    # the same in both orders, sampled beyond PERMUTATIONS_EXACT (20 vs 20) within its Monte Carlo error
    rng = np.random.default_rng(1)
    x, y = rng.normal(0.3, 1, 20), rng.normal(0, 1, 20)
    sampled = h.mean_permutation_p(x, y)
    assert sampled == h.mean_permutation_p(x, y) and abs(sampled - h.mean_permutation_p(y, x)) < 0.01
    # a whole-seed effect: the rank test rejects, the means do not (one failed seed drags a mean): the text says so
    m = measure("success_rate")
    t = h.Test(0.001, 0.999, 0.002, 1.0, 0.05, 0.10, 0.3)
    c = Comparison(Question("a-b", "a-none", "a", "b", "none", "A", "shaping"), "random", m, Improvement(0.9, None),
                   (10, 10), 0.1, t, "primary", 0.03, verdict=h.BETTER, p_difference_adj=0.004, p_mean_adj=0.3)
    note = tables.disagreement(c, "A b vs none", 0.05)
    assert note == ("A b vs none: the rank test shows a difference, the mean-difference test does not (Holm p = "
                    "0.300): the effect is in the ranks, not in the means (means +5.0 pp, medians +10.0 pp).")
    from dataclasses import replace

    assert tables.disagreement(replace(c, p_mean_adj=0.01), "x", 0.05) is None  # both show it


def test_assurance_counts_the_effects_own_uncertainty_by_hand():
    # shaped seeds {1, 0}, unshaped {0, 0}: 60 seeds a side drawn from the observed ones always separate enough to
    # decide (power 1); resampling the two shaped seeds first gives {0, 0} a quarter of the time, and then nothing
    # can be decided: assurance = 1 - 1/4 (4000 studies: sd 0.7 pp)
    x, y = np.array([1.0, 0.0]), np.array([0.0, 0.0])
    assert h.power(x, y, True, 0.0, 0.05, 60, 4000, np.random.default_rng(0)) == 1.0
    assert h.power(x, y, True, 0.0, 0.05, 60, 4000, np.random.default_rng(0), assurance=True) == \
        pytest.approx(0.75, abs=0.025)
    # so its seed count is never below plug-in power's on the same grid, and here none reaches 80%
    grid = [10, 20, 40, 60]
    assert h.seeds_needed(x, y, True, 0.0, 0.05, grid, 0.8, 400, 0) == 10
    assert h.seeds_needed(x, y, True, 0.0, 0.05, grid, 0.8, 400, 0, assurance=True) is None
