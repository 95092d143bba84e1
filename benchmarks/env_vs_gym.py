"""Env throughput the Stable-Baselines3 way: our two VecEnv engines vs SB3 stepping them through its VecEnv
adapter (envs/sb3.py), env-steps/s and peak RSS at N in {1, 16, 64, 256, 1024}.

    python benchmarks/env_vs_gym.py [--quick] [--sizes 1 16 64 256 1024] [--seconds 1] [--repeats 2]

The SB3 side is what an SB3 user writes: `Sb3NavVecEnv(envs.make(cfg, N, backend))`, SB3's VecEnv API
(numpy actions in, numpy arrays and one info dict per env out: terminal observations, time-outs, Monitor's
episode records) over the same batched step, on the batched engine and on pybullet. The ratio is what the
adapter costs. Each cell is a fresh subprocess (its own peak RSS), random actions in [-1, 1]^2, auto-resets
included; cells are interleaved repeat by repeat so the machine's drift hits all alike, and each ratio is taken
within one repeat. Writes the section "env" of reports/benchmarks.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import (
    command_line,
    emit,
    machine_line,
    markdown_table,
    median,
    pin_threads,
    run_worker,
    spread,
    write_section,
)

# (column, worker kind, engine): ours are rsl_rl VecEnvs, SB3's the same engines behind its VecEnv adapter
ENGINES = [
    ("ours batched", "vec", "batched"),
    ("ours pybullet", "vec", "pybullet"),
    ("SB3 adapter (batched)", "sb3", "batched"),
    ("SB3 adapter (pybullet)", "sb3", "pybullet"),
]

NOTE = (
    "Env-steps/s (median of {repeats} interleaved repeat(s), {seconds:g} s of stepping per cell after "
    "building, at least one vector step), random actions, auto-reset on. Ratios: median (min–max) over the "
    "repeats, each within one repeat. Peak RSS: the largest over the repeats, one process per cell."
)
SIDES = (
    "SB3 side: `envs.sb3.Sb3NavVecEnv(envs.make(cfg, N, backend))`, the VecEnv SB3's algorithms step: numpy "
    "arrays and one info dict per env (terminal observation, TimeLimit.truncated, Monitor's episode record) "
    "around the same vectorised step. Ours: `envs.make(cfg, N, backend)` stepped with torch tensors, as our "
    "trainers do. The ratio is the adapter's cost."
)


def measure_sb3(backend: str, n: int, seconds: float) -> dict:
    """env-steps/s of SB3's VecEnv adapter over `n` envs: `seconds` of vector steps, at least one."""
    import numpy as np

    import envs
    from envs.sb3 import Sb3NavVecEnv

    pin_threads()
    venv = Sb3NavVecEnv(envs.make(envs.load_env_cfg(), n, backend=backend, seed=0))
    venv.reset()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(64)]
    venv.step(actions[0])  # warm-up
    steps, t0 = 0, time.perf_counter()
    while steps == 0 or time.perf_counter() - t0 < seconds:
        venv.step(actions[steps % 64])
        steps += 1
    wall = time.perf_counter() - t0
    return {"steps_per_s": steps * n / wall, "measured_s": round(wall, 2)}


def measure_vec(backend: str, n: int, seconds: float) -> dict:
    """env-steps/s of our VecEnv: benchmarks/env_throughput.py's measurement, unchanged."""
    from benchmarks.env_throughput import measure

    out = measure(backend, n, seconds, threads=1)
    return {"steps_per_s": out["steps_per_s"]}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--seconds", type=float, default=1.0, help="measuring time per cell (after building)")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved repeats of every cell")
    ap.add_argument("--quick", action="store_true", help="1 repeat, 0.5 s cells, N in {1, 16, 64}")
    ap.add_argument(
        "--engines",
        nargs="+",
        default=[e[0] for e in ENGINES],
        choices=[e[0] for e in ENGINES],
        metavar="ENGINE",
        help="columns to measure (default: all four)",
    )
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument(
        "--inprocess", action="store_true", help="measure in this process (smoke tests; shared RSS)"
    )
    ap.add_argument("--worker", nargs=3, metavar=("KIND", "BACKEND", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        kind, backend, n = args.worker
        pin_threads()
        emit((measure_vec if kind == "vec" else measure_sb3)(backend, int(n), args.seconds))
        return
    if args.quick:
        args.repeats, args.seconds, args.sizes = 1, 0.5, [n for n in args.sizes if n <= 64]
    engines = [e for e in ENGINES if e[0] in args.engines]
    if any(kind == "sb3" for _, kind, _ in engines) and importlib.util.find_spec("stable_baselines3") is None:
        raise SystemExit(
            "error: stable-baselines3 is not installed; allowed: install the bench extra "
            "(pip install -e '.[bench]'), or --engines 'ours batched' 'ours pybullet'."
        )

    cells: dict[tuple[str, int], list[dict]] = {}
    for _ in range(args.repeats):
        for n in args.sizes:
            for name, kind, backend in engines:
                cell = [__file__, "--worker", kind, backend, str(n), "--seconds", str(args.seconds)]
                out = run_worker(cell, timeout=600, inprocess=main if args.inprocess else None)
                cells.setdefault((name, n), []).append(out)
                print(
                    f"  {name:34s} N={n:5d}: "
                    + (f"{out['steps_per_s']:>12,.0f} steps/s" if "error" not in out else out["error"]),
                    file=sys.stderr,
                )

    def rate(name: str, n: int) -> str:
        runs = [r for r in cells.get((name, n), []) if "error" not in r]
        if not runs:
            errs = [r["error"] for r in cells.get((name, n), [])]
            return f"failed: {errs[0]}" if errs else "not run"
        return f"{median(r['steps_per_s'] for r in runs):,.0f}"

    def rss(name: str, n: int) -> str:
        runs = [r for r in cells.get((name, n), []) if "error" not in r]
        return f"{max(r['peak_rss_mb'] for r in runs):,.0f}" if runs else "–"

    def ratios(a: str, b: str, n: int) -> str:
        pairs = zip(cells.get((a, n), []), cells.get((b, n), []))
        return spread(
            x["steps_per_s"] / y["steps_per_s"] for x, y in pairs if "error" not in x and "error" not in y
        )

    sb3_b, sb3_p = ENGINES[2][0], ENGINES[3][0]
    short = ["ours batched", "ours pybullet", "SB3 adapter (batched)", "SB3 adapter (pybullet)"]
    rates = markdown_table(
        [
            "N",
            *(f"{s} steps/s" for s in short),
            "ours batched / SB3 adapter (batched)",
            "ours pybullet / SB3 adapter (pybullet)",
        ],
        [
            [
                n,
                *(rate(e[0], n) for e in ENGINES),
                ratios("ours batched", sb3_b, n),
                ratios("ours pybullet", sb3_p, n),
            ]
            for n in args.sizes
        ],
    )
    memory = markdown_table(
        ["N", *(f"{s} peak RSS MB" for s in short)], [[n, *(rss(e[0], n) for e in ENGINES)] for n in args.sizes]
    )
    body = "\n".join(
        [
            "## 1. Env throughput: our VecEnv engines vs SB3 stepping them through its VecEnv adapter",
            "",
            f"Command: `{command_line()}`  ",
            f"Machine: {machine_line()}.",
            "",
            NOTE.format(repeats=args.repeats, seconds=args.seconds),
            "",
            rates,
            "",
            memory,
            "",
            SIDES,
        ]
    )
    print(body)
    if not args.no_write:
        write_section("env", body, args.report)


if __name__ == "__main__":
    main()
