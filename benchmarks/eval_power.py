"""How many evaluation episodes per run: the smallest count at which a 5 pp success difference is resolved.

    python benchmarks/eval_power.py [--seeds 10] [--sims 300] [--questions 2]

The report's primary verdict on success is "shaping better" where the two-sided exact Mann-Whitney test over seeds
(pipeline.report.hypotheses.rank_pvalues) rejects "no difference" at Holm's level for the primary family: alpha / 2
for its 2 questions (PPO, DDPG) at the first step, the strictest one meets (`--questions 1` gives alpha). Each seed's
success rate is itself an estimate from `episodes` evaluation episodes, and that binomial noise blurs the ranking of
the seeds. This script simulates it: every seed of the unshaped variant succeeds with probability p, every seed of
the shaped one with p + 5 pp (optionally each seed's p drawn with a seed-to-seed spread), and counts how often the
verdict says "better" (power) -- and, with no difference at all, how often it wrongly says "better" or "worse"
(false-positive rate). The table shows where the episode count stops mattering: past it, the seeds' own spread
decides.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.report.hypotheses import rank_pvalues, two_sided  # noqa: E402


def verdict_rate(rng, p_base, diff, spread, episodes, seeds, sims, alpha):
    """Share of simulated studies whose test says shaped better, and shaped worse, at level alpha."""
    p_x = np.clip(rng.normal(p_base + diff, spread, (sims, seeds)), 0, 1)
    p_y = np.clip(rng.normal(p_base, spread, (sims, seeds)), 0, 1)
    x = rng.binomial(episodes, p_x) / episodes
    y = rng.binomial(episodes, p_y) / episodes
    above = below = 0
    for s in range(sims):
        g, l = rank_pvalues(x[s], y[s])
        if two_sided(g, l) <= alpha:
            above += g < l
            below += l < g
    return above / sims, below / sims


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="seeds per variant (the default matrix)")
    ap.add_argument("--sims", type=int, default=300)
    ap.add_argument("--episodes", type=int, nargs="+", default=[25, 50, 100, 200, 400, 800])
    ap.add_argument("--diff", type=float, default=0.05)
    ap.add_argument("--questions", type=int, default=2, help="primary questions in the Holm family")
    ap.add_argument("--alpha", type=float, default=0.05, help="report.verdict.alpha")
    args = ap.parse_args()
    alpha = args.alpha / args.questions
    rng = np.random.default_rng(0)
    print(f"{args.seeds} seeds per variant, {args.sims} simulated studies per cell; verdict 'better' = two-sided "
          f"exact rank test at {alpha:.4g} ({args.questions} primary questions, Holm's first step)\n")
    print(f"| episodes per run | power, p = 0.50 -> {0.5 + args.diff:.2f} | power, p = 0.80 -> {0.8 + args.diff:.2f} "
          f"| power, 0.80 -> {0.8 + args.diff:.2f}, seed spread 5 pp | false verdicts, no difference (p = 0.50) |")
    print("|---:|---:|---:|---:|---:|")
    chosen, chosen_high = None, None
    for n in args.episodes:
        worst, _ = verdict_rate(rng, 0.5, args.diff, 0.0, n, args.seeds, args.sims, alpha)
        high, _ = verdict_rate(rng, 0.8, args.diff, 0.0, n, args.seeds, args.sims, alpha)
        spread, _ = verdict_rate(rng, 0.8, args.diff, 0.05, n, args.seeds, args.sims, alpha)
        fa, fb = verdict_rate(rng, 0.5, 0.0, 0.0, n, args.seeds, args.sims, alpha)
        print(f"| {n} | {worst:.0%} | {high:.0%} | {spread:.0%} | {fa + fb:.0%} |", flush=True)
        if chosen is None and worst >= 0.8:
            chosen = n
        if chosen_high is None and high >= 0.8:
            chosen_high = n
    print(f"\nsmallest count with >= 80% power at p = 0.5: {chosen}; at p = 0.8: {chosen_high}")


if __name__ == "__main__":
    main()
