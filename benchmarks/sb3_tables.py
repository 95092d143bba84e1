"""The tables of benchmarks/train_vs_sb3.py: both sides' settings, throughput and its profile, and time to
solve, from the pairs the orchestration collected."""

from __future__ import annotations

import argparse

from benchmarks.common import markdown_table, median, spread
from benchmarks.sb3_hparams import ALGOS, shared_hparams
from benchmarks.sb3_runs import bench_cfg, succeeded
from benchmarks.solve_clock import CATEGORIES


def hparam_table(a: argparse.Namespace) -> str:
    """Both sides' settings, from the same config."""
    rows = []
    for algo in a.algos:
        spec = ALGOS[algo]
        rows += [[spec.label, *row] for row in spec.settings(shared_hparams(algo, bench_cfg(a, algo)))]
    rows += [
        [
            "both",
            "shaping / reward",
            f"shaping={a.shaping}, reward=progress",
            "reward=progress (same env cfg)",
        ],
        [
            "both",
            "engine",
            f"batched ({a.num_envs} envs in one VecEnv)",
            f"{a.sb3_backend} ({a.num_envs} envs in one VecEnv, through envs.sb3.Sb3NavVecEnv)",
        ],
        ["both", "threads", "torch 1 thread, OMP/MKL 1", "torch 1 thread, OMP/MKL 1"],
    ]
    return markdown_table(["algo", "setting", "ours (conf/algo)", "SB3"], rows, "llll")


def throughput_tables(a: argparse.Namespace, pairs: dict[str, list[tuple[dict, dict]]]) -> tuple[str, str]:
    rows, prof_rows = [], []
    for algo, ps in pairs.items():
        spec = ALGOS[algo]
        ok = [(o, s) for o, s in ps if succeeded(o) and succeeded(s)]
        ratios = [o["steps_per_s"] / s["steps_per_s"] for o, s in ok]
        med = median(ratios)
        verdict = "–" if med is None else ("met" if med >= spec.target else "missed")
        errs = [r["error"] for p in ps for r in p if "error" in r]
        rows.append(
            [
                spec.label,
                spread((o["steps_per_s"] for o, _ in ps if succeeded(o)), ",.0f"),
                spread((s["steps_per_s"] for _, s in ps if succeeded(s)), ",.0f"),
                spread(ratios),
                spread(o["steps_per_cpu_s"] / s["steps_per_cpu_s"] for o, s in ok),
                f"≥ {spec.target:g}×",
                verdict + (f" ({len(errs)} failed: {errs[0]})" if errs else ""),
                f"{median(o['peak_rss_mb'] for o, _ in ps if 'peak_rss_mb' in o) or 0:,.0f}",
                f"{median(s['peak_rss_mb'] for _, s in ps if 'peak_rss_mb' in s) or 0:,.0f}",
                (
                    f"{median(o.get('window_env_steps') for o, _ in ps) or 0:,.0f} / "
                    f"{median(s.get('window_env_steps') for _, s in ps) or 0:,.0f}"
                ),
            ]
        )
        for side, idx in (("ours", 0), ("SB3", 1)):
            runs = [p[idx] for p in ps if succeeded(p[idx])]
            if not runs:
                continue
            shares = {
                c: median(r["profile"][c] / r["window_s"] for r in runs) for c in (*CATEGORIES, "other")
            }
            per_step = {
                c: median(r["profile"][c] / r["window_env_steps"] * 1e6 for r in runs)
                for c in (*CATEGORIES, "other")
            }
            prof_rows.append(
                [
                    f"{spec.label} {side}",
                    *(f"{shares[c]:.0%} ({per_step[c]:.0f})" for c in (*CATEGORIES, "other")),
                    f"{1e6 / median(r['steps_per_s'] for r in runs):.0f}",
                ]
            )
    table = markdown_table(
        [
            "algo",
            "ours env-steps/s",
            "SB3 env-steps/s",
            "ours / SB3 per pair",
            "same, per CPU-second",
            "target",
            "verdict",
            "ours peak RSS MB",
            "SB3 peak RSS MB",
            "window env steps (ours / SB3)",
        ],
        rows,
    )
    prof = markdown_table(["run", *CATEGORIES, "other", "µs per env step"], prof_rows)
    return table, prof


def solve_table(a: argparse.Namespace, pairs: dict[str, list[tuple[dict, dict]]]) -> str:
    def cell(r: dict, cap: float) -> str:
        if "error" in r:
            return f"failed: {r['error']}"
        if r["reached"]:
            x = r["reached"]
            return f"{x['t']:.0f} s ({x['env_steps']:,} steps, {x['episodes']} ep., {x['success']:.0%})"
        best = max((e[3] for e in r["evals"]), default=float("nan"))
        return f"not reached in {cap:.0f} s (best {best:.0%}, {r['env_steps']:,} steps)"

    rows = []
    for algo, ps in pairs.items():
        cap = a.cap[algo]
        for o, s in ps:
            if "error" not in o and "error" not in s and o["reached"] and s["reached"]:
                ratio = f"{s['reached']['t'] / o['reached']['t']:.2f}"
            elif "error" not in o and "error" not in s and o["reached"]:
                ratio = f"> {cap / o['reached']['t']:.2f}"
            else:
                ratio = "–"
            rows.append(
                [
                    ALGOS[algo].label,
                    o["seed"],
                    cell(o, cap),
                    cell(s, cap),
                    ratio,
                    f"{o.get('startup_s', float('nan')):.1f} / {s.get('startup_s', float('nan')):.1f}",
                    f"{o.get('peak_rss_mb', 0):,.0f} / {s.get('peak_rss_mb', 0):,.0f}",
                ]
            )
    return markdown_table(
        [
            "algo",
            "seed",
            f"ours: time to {a.target:.0%}",
            f"SB3: time to {a.target:.0%}",
            "SB3 / ours time",
            "start-up s (ours / SB3)",
            "peak RSS MB (ours / SB3)",
        ],
        rows,
    )


THROUGHPUT_NOTE = (
    "env-steps/s over the window after the first update cycle ({windows}), up to a budget of {budgets} env "
    "steps; no evaluation. "
    "Cells: median (min–max); the ratio is taken within each pair (the verdict reads it); per CPU-second "
    "divides by each worker's own CPU time instead, which other processes on the machine disturb less. "
    "Peak RSS: the worker process (median over the runs)."
)
PROFILE_NOTE = (
    "Where the time goes (same window, median share of wall time, µs per env step in brackets): env = the "
    "engine step (SB3: with its VecEnv adapter's numpy arrays and infos), act = policy forward and storing "
    "transitions, learn = the update's forward, loss and bookkeeping (GAE included), backward = "
    "`Tensor.backward`, optimizer = `Adam.step`, logging = episode recorder, MLflow metrics and "
    "checkpoints / SB3 logger and episode-info buffer, other = the rest of the loop."
)
SOLVE_NOTE = (
    "Training wall time (evaluation excluded; start-up excluded and shown apart) until the first evaluation "
    "at ≥ {target:.0%}: `pipeline.evaluate.rollout` of the deterministic policy, {episodes} single-goal "
    "episodes on the {backend} engine, seed {seed} for every evaluation of both sides, every {every:,} "
    "training env steps (checked once per update cycle). Caps: {caps} "
    'of training per run; "not reached in T" is what it says.'
)
