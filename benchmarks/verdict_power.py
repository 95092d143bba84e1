"""How often the report's verdicts are wrong, and how often they decide: a simulation over the observed seeds.

    python benchmarks/verdict_power.py [--experiment paper] [--sims 1000] [--seeds 10 20] [--seq-sims 200]
    python benchmarks/verdict_power.py --seeds-csv reports/pooled/results/seeds.csv   # from a committed report
    python benchmarks/verdict_power.py --seeds --seq-sims 2500 --seeds-csv ...       # AdaStop's rates alone

Reads each variant's per-seed primary measure (report.verdict.primary: success from random starts) from the
experiment's evaluated runs (dvc repro first), then simulates studies by drawing seeds with replacement from them
and deciding the primary family exactly as the report does (pipeline.report.hypotheses: exact rank tests, TOST
within the declared margin, Holm over the algorithms' questions), and as pipeline.adaptive does (AdaStop, groups of
adaptive.group seeds up to adaptive.interims):
- false verdicts under no effect: both sides of every algorithm's question drawn from its unshaped variant's seeds;
  any "better" or "worse" in the family is a family-wise error (it must stay below report.verdict.alpha);
- power at the observed effects: shaped seeds from the shaped variant, where it was evaluated;
- equivalence at the margin: the shaped side shifted by exactly +margin, where "equivalent" is false (the TOST's
  error, below alpha), and the equivalence verdicts under no effect (its power there).

    python benchmarks/verdict_power.py --seeds-csv reports/pooled/results/seeds.csv --assurance ddpg \
        --seeds 20 30 40 50 60 70 80 100 --adastop 10:8 20:4 [--populations 400 --sims 200 --seq-sims 200]

sizes one algorithm's question by assurance (O'Hagan et al. 2005): the chance to decide it counting the uncertainty
of the effect too. Each of --populations draws resamples every arm's observed seeds with replacement (a plausible
truth), then --sims studies from that truth are decided as the report decides its primary family of one question
(pipeline.report.hypotheses.power: a difference on that truth's side, or equivalence; the normal approximation the
report's seeds_needed uses); beside it the plug-in power (the observed seeds taken as the truth). --adastop G:K runs
the same populations through AdaStop in groups of G seeds a side, at most K interims: its assurance and the seeds a
side it used on average, for the fixed-or-sequential choice.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from envs.config import ConfigError, require  # noqa: E402
from envs.schema import check_row  # noqa: E402
from pipeline.adaptive import ADASTOP_VERDICTS, Study  # noqa: E402
from pipeline.report import hypotheses  # noqa: E402
from pipeline.report.measures import BASELINE, measure  # noqa: E402


def observed(experiment: str, seeds_csv: Path | None) -> tuple[dict[str, np.ndarray], object, object]:
    """Per variant, the primary measure of every evaluated seed (from the experiment's runs, or from a report's
    results/seeds.csv); the config and the primary Measure."""
    from pipeline.cells import cells
    from pipeline.params import recompose
    from pipeline.report.inputs import load

    cfg = recompose([f"experiment={experiment}"])
    p = cfg.report.verdict.primary
    m = measure(str(p.measure))
    if seeds_csv is not None:
        found: dict[str, list[float]] = {}
        try:
            with open(seeds_csv) as fh:
                rows = [check_row("seeds.csv", r, "--seeds-csv", seeds_csv, f"{seeds_csv}:{i}", "name a report's "
                                  "results/seeds.csv") for i, r in enumerate(csv.DictReader(fh), start=2)]
            for r in rows:
                if r["group"] == str(p.group) and r["measure"] == m.key:
                    require(not m.key.endswith("_rate") or 0 <= r["value"] <= 1, "--seeds-csv", str(seeds_csv),
                            f"its {m.key} {r['value']!r} of {r['variant']} seed {r['seed']} is no rate in [0, 1]")
                    found.setdefault(r["variant"], []).append(r["value"])
        except (OSError, ValueError) as err:  # UnicodeDecodeError is a ValueError; ConfigError says its own sentence
            sys.exit(f"error: {err}" if isinstance(err, ConfigError) else f"error: --seeds-csv = {str(seeds_csv)!r} "
                     f"is invalid: not a report's results/seeds.csv ({type(err).__name__}).")
        if not found:
            sys.exit(f"error: --seeds-csv = {str(seeds_csv)!r} is invalid: it holds no {m.key} of group {p.group}.")
        return {k: np.array(v) for k, v in found.items()}, cfg, m
    done = [c for c in cells(cfg) if (c.eval_dir / "eval.json").is_file() and (c.run_dir / "episodes.csv").is_file()]
    if not done:
        sys.exit(f"error: experiment {experiment!r} has no evaluated runs; run its pipeline first (dvc repro)")
    values: dict[str, list[float]] = {}
    for run in load(cfg, done):
        values.setdefault(run.cell.variant, []).append(m.per_seed(run, str(p.group)))
    return {k: np.array(v) for k, v in values.items()}, cfg, m


def questions(values: dict[str, np.ndarray]) -> list[tuple[str, str | None]]:
    """(baseline variant, shaped variant or None where it was not evaluated) per algorithm with a baseline."""
    algos = sorted({v.split("-", 1)[0] for v in values})
    out = []
    for a in algos:
        base = f"{a}-{BASELINE}"
        if base in values:
            shaped = next((v for v in values if v.startswith(f"{a}-") and v != base), None)
            out.append((base, shaped))
    return out


def fixed(draws: list[tuple[np.ndarray, np.ndarray]], primary, margin: float, alpha: float) -> list[str]:
    return [v for v, _, _ in hypotheses.family(
        [hypotheses.test(x, y, primary.higher_is_better, margin) for x, y in draws], alpha)]


def sequential(pools: list[tuple[np.ndarray, np.ndarray]], cfg, primary, rng: np.random.Generator
               ) -> tuple[list[str], int]:
    """AdaStop over the family's questions (pipeline.adaptive.Study), seeds drawn from the pools group by group;
    (verdicts, seeds a side used by the longest-running question)."""
    a = cfg.adaptive
    n, k_max = int(a.group), int(a.interims)
    pairs = [(2 * i, 2 * i + 1) for i in range(len(pools))]
    study = Study(cfg, pairs, 2 * len(pools), int(rng.integers(2**31)))
    sign = 1.0 if primary.higher_is_better else -1.0
    values = [np.zeros(0) for _ in range(2 * len(pools))]
    used = 0
    for k in range(k_max):
        for q, (xs, ys) in enumerate(pools):
            for i, pool in ((2 * q, xs), (2 * q + 1, ys)):
                values[i] = np.concatenate([values[i], sign * rng.choice(pool, n)])
        used += n
        study.update(values)
        if study.is_finished:
            break
    return [ADASTOP_VERDICTS[study.decision(p)] for p in pairs], used


def assurance(x: np.ndarray, y: np.ndarray, primary, margin: float, alpha: float, n: int, populations: int,
              sims: int, seed: int) -> tuple[float, float]:
    """(plug-in power, assurance) of a fixed design with n seeds a side, shaped seeds x against baseline y: power at
    the observed seeds, and its mean over `populations` bootstrap resamples of each arm (the effect resampled too)."""
    rng = np.random.default_rng([seed, n])
    plug = hypotheses.power(x, y, primary.higher_is_better, margin, alpha, n, populations * sims, rng)
    total = 0.0
    for px, py in bootstrap_populations(x, y, populations, seed):
        total += hypotheses.power(px, py, primary.higher_is_better, margin, alpha, n, sims, rng)
    return plug, total / populations


def bootstrap_populations(x: np.ndarray, y: np.ndarray, populations: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each arm's observed seeds resampled with replacement, `populations` times: plausible truths, the same ones for
    every design compared (common random numbers, so one design's row differs from another's by the design)."""
    rng = np.random.default_rng([seed, 2**31 - 1])
    return [(rng.choice(x, len(x)), rng.choice(y, len(y))) for _ in range(populations)]


def adastop_assurance(x: np.ndarray, y: np.ndarray, cfg, primary, group: int, interims: int, populations: int,
                      seed: int) -> tuple[float, float]:
    """(assurance, mean seeds a side used) of AdaStop in groups of `group` seeds a side, at most `interims`: one study
    per bootstrap population, decided where AdaStop rejects on the population's side (it has no "equivalent")."""
    from pipeline.cells import with_values

    # adastop normalises wrongly with fewer permutations than the first interim's C(2 group, group) (adaptive.validate)
    b = max(int(cfg.adaptive.permutations), math.comb(2 * group, group) + 1)
    c = with_values(cfg, {"adaptive.group": group, "adaptive.interims": interims, "adaptive.permutations": b})
    rng = np.random.default_rng([seed, group, interims])
    decided = used = 0.0
    for px, py in bootstrap_populations(x, y, populations, seed):
        (verdict,), seeds = sequential([(px, py)], c, primary, rng)
        lean = hypotheses.BETTER if (np.mean(px) >= np.mean(py)) == primary.higher_is_better else hypotheses.WORSE
        decided += verdict == lean
        used += seeds
    return decided / populations, used / populations


def size(args, values: dict[str, np.ndarray], cfg, primary, margin: float, alpha: float) -> None:
    """--assurance ALGO: the fixed design's plug-in power and assurance per seed count, then AdaStop's designs."""
    base, shaped = f"{args.assurance}-{BASELINE}", next(
        (v for v in values if v.startswith(f"{args.assurance}-") and not v.endswith(f"-{BASELINE}")), None)
    if base not in values or shaped is None:
        sys.exit(f"error: --assurance {args.assurance!r} needs the variants {base} and a shaped one in the seeds")
    x, y = values[shaped], values[base]
    print(f"{shaped} against {base}: one question at level {alpha}, margin ±{margin}; "
          f"{args.populations} bootstrap populations x {args.sims} studies per fixed design\n")
    print("| design | seeds a side | plug-in power | assurance | wall s |")
    print("|---|---:|---:|---:|---:|")
    for n in args.seeds:
        t0 = time.perf_counter()
        plug, sure = assurance(x, y, primary, margin, alpha, n, args.populations, args.sims, args.seed)
        print(f"| fixed | {n} | {plug:.1%} | {sure:.1%} | {time.perf_counter() - t0:.0f} |", flush=True)
    for spec in args.adastop:
        g, k = (int(v) for v in spec.split(":"))
        t0 = time.perf_counter()
        sure, used = adastop_assurance(x, y, cfg, primary, g, k, args.seq_sims, args.seed)
        print(f"| AdaStop, {g} per interim, <= {k} (at most {g * k}) | {used:.1f} (expected) | n/a | {sure:.1%} "
              f"| {time.perf_counter() - t0:.0f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", default="paper")
    ap.add_argument("--sims", type=int, default=1000, help="simulated fixed-design studies per row")
    ap.add_argument("--seq-sims", type=int, default=200, help="simulated sequential studies per row")
    ap.add_argument("--seeds", type=int, nargs="*", default=[10, 20],
                    help="seeds a side of the fixed design (none given: the sequential design alone)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds-csv", type=Path, default=None,
                    help="a report's results/seeds.csv instead of the experiment's runs (e.g. reports/pooled/...)")
    ap.add_argument("--assurance", metavar="ALGO", default=None,
                    help="size ALGO's question alone by assurance over --seeds (see the docstring)")
    ap.add_argument("--populations", type=int, default=400, help="--assurance: bootstrap populations")
    ap.add_argument("--level", type=float, default=None, help="--assurance: the test's level instead of "
                    "report.verdict.alpha (e.g. 0.025, Holm's first step over two primaries)")
    ap.add_argument("--adastop", nargs="*", default=[], metavar="G:K",
                    help="--assurance: AdaStop designs, G seeds a side per interim, at most K interims")
    args = ap.parse_args()
    values, cfg, primary = observed(args.experiment, args.seeds_csv)
    alpha = float(cfg.report.verdict.alpha)
    m = cfg.report.verdict.margins.get(primary.key)
    margin = 0.0 if m is None else float(m.delta)
    if args.assurance:
        size(args, values, cfg, primary, margin, alpha if args.level is None else args.level)
        return
    qs = questions(values)
    source = args.seeds_csv or f"experiment {args.experiment}"
    print(f"{source}: primary {primary.key} ({cfg.report.verdict.primary.group}), observed "
          + "; ".join(f"{k} {len(v)} seeds mean {v.mean():.3f}" for k, v in sorted(values.items()))
          + f"; family of {len(qs)} questions at alpha {alpha}, margin ±{margin}\n")

    def rate(kind: str, n: int | None, sims: int) -> tuple[float, np.ndarray, float, float]:
        """(any false verdict, each question's share decided, share equivalent, mean seeds a side) over sims."""
        rng = np.random.default_rng([args.seed, n or 0, len(kind)])
        false = equiv = seeds = 0.0
        decided = np.zeros(len(qs))
        for _ in range(sims):
            pools = []
            for base, shaped in qs:
                y = values[base]
                x = {"null": y, "power": values[shaped] if shaped else y, "margin": y + margin}[kind]
                pools.append((x, y))
            if n is None:
                verdicts, used = sequential(pools, cfg, primary, rng)
            else:
                draws = [(rng.choice(x, n), rng.choice(y, n)) for x, y in pools]
                verdicts, used = fixed(draws, primary, margin, alpha), n
            wrong = {"null": (hypotheses.BETTER, hypotheses.WORSE), "power": (),
                     "margin": (hypotheses.EQUIVALENT,)}[kind]
            false += any(v in wrong for v in verdicts)
            decided += np.array([v != hypotheses.INCONCLUSIVE for v in verdicts], dtype=float)
            equiv += np.mean([v == hypotheses.EQUIVALENT for v in verdicts])
            seeds += used
        return false / sims, decided / sims, equiv / sims, seeds / sims

    a = cfg.adaptive
    designs = [(f"fixed, {n} seeds a side", n, args.sims) for n in args.seeds]
    designs.append((f"sequential (AdaStop, {a.group} per interim, <= {a.interims})", None, args.seq_sims))
    algos = " · ".join(base.split("-", 1)[0] + ("" if shaped else " (no shaped runs: no effect)") for base, shaped in qs)
    print(f"| design | false verdicts, no effect (family-wise) | equivalent, no effect | decided, observed effects "
          f"({algos}) | seeds a side, observed effects | false 'equivalent' at the margin | wall s |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, n, sims in designs:
        t0 = time.perf_counter()
        null_false, _, null_equiv, _ = rate("null", n, sims)
        _, power, _, used = rate("power", n, sims)
        margin_false, _, _, _ = rate("margin", n, sims) if n is not None else (float("nan"),) * 4
        margin_cell = "n/a (no equivalence test)" if n is None else f"{margin_false:.1%}"
        equiv_cell = "n/a" if n is None else f"{null_equiv:.1%}"
        power_cell = " · ".join(f"{x:.0%}" for x in power)
        print(f"| {name} | {null_false:.1%} | {equiv_cell} | {power_cell} | {used:.1f} | {margin_cell} "
              f"| {time.perf_counter() - t0:.0f} |", flush=True)
    print(f"\n{args.sims} fixed / {args.seq_sims} sequential simulated studies per cell; 'decided': per question, the "
          "share of studies with a verdict other than inconclusive.")


if __name__ == "__main__":
    main()
