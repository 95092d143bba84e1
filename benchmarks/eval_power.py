"""How many evaluation episodes per run: the smallest count at which a 5 pp success difference is resolved.

    python benchmarks/eval_power.py [--seeds 10] [--sims 300] [--reps 2000]

The report's verdict on a measure is "shaping better" only where the stratified-bootstrap interval of
P(shaped > unshaped) (rliable's probability of improvement over seeds) lies above 0.5; that interval is
family-wise (Bonferroni over the report's 14 comparisons: 2 algorithms x 7 measures), at 1 - 0.05 / 14 =
99.64% (`--comparisons 1` gives the single-comparison 95%). Each seed's success
rate is itself an estimate from `episodes` evaluation episodes, and that binomial noise blurs the ranking of
the seeds. This script simulates it: every seed of the unshaped variant succeeds with probability p, every
seed of the shaped one with p + 5 pp (optionally each seed's p drawn with a seed-to-seed spread), and counts
how often the verdict says "better" (power) -- and, with no difference at all, how often it wrongly says
"better" or "worse" (false-positive rate). The estimator is rliable's: the script checks its vectorised
Mann-Whitney bootstrap against `rliable.library.get_interval_estimates` on one case before it starts.
The table shows where the episode count stops mattering: past it, the seeds' own spread decides.
"""

from __future__ import annotations

import argparse

import numpy as np
from rliable import library as rly
from rliable import metrics as rlm


def p_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mann-Whitney P(X > Y) + 0.5 P(X = Y) over seeds, for a batch: x [B, n], y [B, m] -> [B]."""
    gt = (x[:, :, None] > y[:, None, :]).mean((1, 2))
    eq = (x[:, :, None] == y[:, None, :]).mean((1, 2))
    return gt + 0.5 * eq


def verdict_rate(rng, p_base, diff, spread, episodes, seeds, sims, reps, conf):
    """Share of simulated studies whose P(improvement) interval lies above 0.5, and below 0.5."""
    p_x = np.clip(rng.normal(p_base + diff, spread, (sims, seeds)), 0, 1)
    p_y = np.clip(rng.normal(p_base, spread, (sims, seeds)), 0, 1)
    x = rng.binomial(episodes, p_x) / episodes
    y = rng.binomial(episodes, p_y) / episodes
    above = below = 0
    for s in range(sims):
        # stratified bootstrap: resample each variant's seeds independently
        bx = x[s][rng.integers(0, seeds, (reps, seeds))]
        by = y[s][rng.integers(0, seeds, (reps, seeds))]
        lo, hi = np.quantile(p_improvement(bx, by), [(1 - conf) / 2, (1 + conf) / 2])
        above += lo > 0.5
        below += hi < 0.5
    return above / sims, below / sims


def check_against_rliable(rng, reps: int) -> None:
    """The vectorised estimator equals rliable's point estimate, and its interval agrees within 0.03."""
    x, y = rng.binomial(200, 0.85, 10) / 200, rng.binomial(200, 0.80, 10) / 200
    point, ci = rly.get_interval_estimates(
        {"pair": [x[:, None], y[:, None]]}, rlm.probability_of_improvement, reps=reps,
        random_state=np.random.RandomState(0),
    )
    ours = p_improvement(x[None], y[None])[0]
    assert abs(float(point["pair"]) - ours) < 1e-12, (point["pair"], ours)
    bx, by = x[rng.integers(0, 10, (reps, 10))], y[rng.integers(0, 10, (reps, 10))]
    lo, hi = np.quantile(p_improvement(bx, by), [0.025, 0.975])
    assert abs(lo - ci["pair"][0]) < 0.03 and abs(hi - ci["pair"][1]) < 0.03, ((lo, hi), ci["pair"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="seeds per variant (the default matrix)")
    ap.add_argument("--sims", type=int, default=300)
    ap.add_argument("--reps", type=int, default=2000, help="bootstrap resamples per simulated study")
    ap.add_argument("--episodes", type=int, nargs="+", default=[25, 50, 100, 200, 400, 800])
    ap.add_argument("--diff", type=float, default=0.05)
    ap.add_argument("--comparisons", type=int, default=14, help="the report's comparisons (Bonferroni)")
    ap.add_argument("--confidence", type=float, default=0.95, help="report.confidence")
    args = ap.parse_args()
    conf = 1 - (1 - args.confidence) / args.comparisons
    rng = np.random.default_rng(0)
    check_against_rliable(rng, 4000)
    print(f"{args.seeds} seeds per variant, {args.sims} simulated studies per cell, {args.reps} bootstrap "
          f"resamples; verdict 'better' = {100 * conf:.4g}% CI of P(improvement) above 0.5 "
          f"({args.comparisons} comparisons)\n")
    print(f"| episodes per run | power, p = 0.50 -> {0.5 + args.diff:.2f} | power, p = 0.80 -> {0.8 + args.diff:.2f} "
          f"| power, 0.80 -> {0.8 + args.diff:.2f}, seed spread 5 pp | false verdicts, no difference (p = 0.50) |")
    print("|---:|---:|---:|---:|---:|")
    chosen, chosen_high = None, None
    for n in args.episodes:
        worst, _ = verdict_rate(rng, 0.5, args.diff, 0.0, n, args.seeds, args.sims, args.reps, conf)
        high, _ = verdict_rate(rng, 0.8, args.diff, 0.0, n, args.seeds, args.sims, args.reps, conf)
        spread, _ = verdict_rate(rng, 0.8, args.diff, 0.05, n, args.seeds, args.sims, args.reps, conf)
        fa, fb = verdict_rate(rng, 0.5, 0.0, 0.0, n, args.seeds, args.sims, args.reps, conf)
        print(f"| {n} | {worst:.0%} | {high:.0%} | {spread:.0%} | {fa + fb:.0%} |")
        if chosen is None and worst >= 0.8:
            chosen = n
        if chosen_high is None and high >= 0.8:
            chosen_high = n
    print(f"\nsmallest count with >= 80% power at p = 0.5: {chosen}; at p = 0.8: {chosen_high}")


if __name__ == "__main__":
    main()
