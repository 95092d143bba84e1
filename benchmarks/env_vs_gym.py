"""Env throughput the Stable-Baselines3 way: our two VecEnv engines vs SB3's DummyVecEnv stepping N copies of
our gymnasium wrapper one at a time, env-steps/s and peak RSS at N in {1, 16, 64, 256, 1024}.

    python benchmarks/env_vs_gym.py [--quick] [--sizes 1 16 64 256 1024] [--seconds 1] [--repeats 2]

The SB3 side is what an SB3 user writes: `make_vec_env("lyapnav/TurtleBot3Stage2-v0", n_envs=N,
vec_env_cls=DummyVecEnv)` (gymnasium.make + Monitor per copy), with the gym env on the batched engine (its
default) and on pybullet. Each cell is a fresh subprocess (its own peak RSS), random actions in [-1, 1]^2,
auto-resets included; cells are interleaved repeat by repeat so the machine's drift hits all alike, and each
ratio is taken within one repeat. Writes the section "env" of reports/benchmarks.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import (
    ENV_ID,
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

# (column, worker kind, engine): ours are rsl_rl VecEnvs, SB3's a DummyVecEnv of single gym envs
ENGINES = [
    ("ours batched", "vec", "batched"),
    ("ours pybullet", "vec", "pybullet"),
    ("SB3 DummyVecEnv × gym (batched)", "gym", "batched"),
    ("SB3 DummyVecEnv × gym (pybullet)", "gym", "pybullet"),
]

NOTE = (
    "Env-steps/s (median of {repeats} interleaved repeat(s), {seconds:g} s of stepping per cell after "
    "building; a DummyVecEnv cell steps at least one vector step, so at N = 1024 it runs past that cap), "
    "random actions, auto-reset on. Ratios: median (min–max) over the repeats, each within one repeat. Peak "
    "RSS: the largest over the repeats, one process per cell. gym × pybullet is capped at N ≤ {cap}: each "
    "gym env owns a pybullet client (~33 MB), 1024 of them exceed this machine's 24 GB."
)
SIDES = (
    'SB3 side: `make_vec_env("lyapnav/TurtleBot3Stage2-v0", n_envs=N, vec_env_cls=DummyVecEnv, '
    'env_kwargs={"backend": ...})`, i.e. gymnasium.make (+ its env checker) and SB3\'s Monitor per copy, '
    "stepped one after another: its rate is flat in N, each copy costing one full engine step at N = 1 "
    "(the gym wrapper's scalar core, envs/single.py, with no torch in its step). Ours: "
    "`envs.make(cfg, N, backend)`, one vectorised step for all N."
)


def measure_gym(backend: str, n: int, seconds: float) -> dict:
    """env-steps/s of SB3's DummyVecEnv over `n` gym envs: `seconds` of vector steps, at least one."""
    import numpy as np
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    import envs  # noqa: F401  (registers the gym id)

    pin_threads()
    t0 = time.perf_counter()
    venv = make_vec_env(ENV_ID, n_envs=n, seed=0, vec_env_cls=DummyVecEnv, env_kwargs={"backend": backend})
    venv.reset()
    build = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(64)]
    venv.step(actions[0])  # warm-up
    steps, t0 = 0, time.perf_counter()
    while steps == 0 or time.perf_counter() - t0 < seconds:
        venv.step(actions[steps % 64])
        steps += 1
    wall = time.perf_counter() - t0
    return {"steps_per_s": steps * n / wall, "build_s": round(build, 2), "measured_s": round(wall, 2)}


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
    ap.add_argument(
        "--gym-pybullet-max",
        type=int,
        default=64,
        help="largest N for gym × pybullet: one pybullet client per gym env is ~33 MB",
    )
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
        emit((measure_vec if kind == "vec" else measure_gym)(backend, int(n), args.seconds))
        return
    if args.quick:
        args.repeats, args.seconds, args.sizes = 1, 0.5, [n for n in args.sizes if n <= 64]
    engines = [e for e in ENGINES if e[0] in args.engines]
    if any(kind == "gym" for _, kind, _ in engines) and importlib.util.find_spec("stable_baselines3") is None:
        raise SystemExit(
            "error: stable-baselines3 is not installed; allowed: install the bench extra "
            "(pip install -e '.[bench]'), or --engines 'ours batched' 'ours pybullet'."
        )

    cells: dict[tuple[str, int], list[dict]] = {}
    for _ in range(args.repeats):
        for n in args.sizes:
            for name, kind, backend in engines:
                if kind == "gym" and backend == "pybullet" and n > args.gym_pybullet_max:
                    continue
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
            if errs:
                return f"failed: {errs[0]}"
            return "not run" if name not in args.engines else f"not run (N > {args.gym_pybullet_max}: memory)"
        return f"{median(r['steps_per_s'] for r in runs):,.0f}"

    def rss(name: str, n: int) -> str:
        runs = [r for r in cells.get((name, n), []) if "error" not in r]
        return f"{max(r['peak_rss_mb'] for r in runs):,.0f}" if runs else "–"

    def ratios(a: str, b: str, n: int) -> str:
        pairs = zip(cells.get((a, n), []), cells.get((b, n), []))
        return spread(
            x["steps_per_s"] / y["steps_per_s"] for x, y in pairs if "error" not in x and "error" not in y
        )

    gym_b, gym_p = ENGINES[2][0], ENGINES[3][0]
    short = ["ours batched", "ours pybullet", "SB3 gym (batched)", "SB3 gym (pybullet)"]
    rates = markdown_table(
        [
            "N",
            *(f"{s} steps/s" for s in short),
            "ours batched / SB3 gym (batched)",
            "ours pybullet / SB3 gym (pybullet)",
        ],
        [
            [
                n,
                *(rate(e[0], n) for e in ENGINES),
                ratios("ours batched", gym_b, n),
                ratios("ours pybullet", gym_p, n),
            ]
            for n in args.sizes
        ],
    )

    def build(n: int) -> str:
        b = [r["build_s"] for r in cells.get((gym_b, n), []) if "build_s" in r]
        return f"{median(b):.1f}" if b else "–"

    memory = markdown_table(
        ["N", *(f"{s} peak RSS MB" for s in short), "SB3 gym (batched): build s"],
        [[n, *(rss(e[0], n) for e in ENGINES), build(n)] for n in args.sizes],
    )
    body = "\n".join(
        [
            "## 1. Env throughput: our VecEnv engines vs SB3's DummyVecEnv over our gym wrapper",
            "",
            f"Command: `{command_line()}`  ",
            f"Machine: {machine_line()}.",
            "",
            NOTE.format(repeats=args.repeats, seconds=args.seconds, cap=args.gym_pybullet_max),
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
