"""The orchestration of benchmarks/train_vs_sb3.py: each run in its own worker process (the script with
--worker), ours and SB3 interleaved pair by pair, and the check, before any run, that each algo's loop kind
matches its SB3 class."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from benchmarks.common import run_worker
from benchmarks.sb3_hparams import ALGOS, compose_cfg, on_policy, sb3_on_policy, shared_hparams

SCRIPT = Path(__file__).with_name("train_vs_sb3.py")
"""The script a worker runs (its --worker mode)."""


# ----------------------------------------------------------------------------------------------------------
# Parent: interleaved runs and the tables


def worker_argv(a: argparse.Namespace, side: str, algo: str, seed: int, phase: str, store: Path) -> list[str]:
    budget = a.steps[algo]
    cap = a.cap[algo] if phase == "solve" else a.throughput_cap
    argv = [
        str(SCRIPT),
        "--worker",
        side,
        "--algo",
        algo,
        "--seed",
        str(seed),
        "--num-envs",
        str(a.num_envs),
        "--shaping",
        a.shaping,
        "--sb3-backend",
        a.sb3_backend,
        "--run-cap",
        str(cap),
        "--max-env-steps",
        str(budget if phase == "throughput" else 10**12),
        "--eval-every",
        str(a.eval_every if phase == "solve" else 0),
        "--eval-episodes",
        str(a.eval_episodes),
        "--eval-backend",
        a.eval_backend,
        "--target",
        str(a.target),
        "--store",
        str(store),
    ]
    for o in a.override:
        argv += ["--override", o]
    return argv


def run_phase(
    a: argparse.Namespace, phase: str, repeats: dict[str, int], store: Path,
    worker_main: Callable[[list[str]], None],
) -> dict[str, list[tuple[dict, dict]]]:
    """Pairs (ours, SB3) per algo, interleaved: ours s0, SB3 s0, ours s1, SB3 s1, ... (`worker_main`: the
    script's main, run in this process with --inprocess)."""
    pairs: dict[str, list[tuple[dict, dict]]] = {}
    for algo in a.algos:
        for seed in range(repeats[algo]):
            pair = []
            for side in ("ours", "sb3"):
                cap = a.cap[algo] if phase == "solve" else a.throughput_cap
                out = run_worker(
                    worker_argv(a, side, algo, seed, phase, store),
                    timeout=cap + 300,
                    inprocess=worker_main if a.inprocess else None,
                )
                out.update(side=side, algo=algo, seed=seed)
                pair.append(out)
                print(
                    f"  {phase:10s} {algo:4s} {side:4s} seed {seed}: "
                    + (
                        out["error"]
                        if "error" in out
                        else f"{out.get('steps_per_s', float('nan')):,.0f} env-steps/s, "
                        f"{out['env_steps']:,} env steps in {out['train_time_s']:.0f} s, stop={out['stop']}, "
                        f"reached={out['reached']}"
                    ),
                    file=sys.stderr,
                )
            pairs.setdefault(algo, []).append((pair[0], pair[1]))
    return pairs


def succeeded(r: dict, key: str = "steps_per_s") -> bool:
    return "error" not in r and r.get(key) is not None


def bench_cfg(a: argparse.Namespace, algo: str):
    return compose_cfg(algo, [f"train.num_envs={a.num_envs}", *a.override])


def check_algos(a: argparse.Namespace) -> dict[str, bool]:
    """Each algo's loop kind (True: on-policy) from our config, checked against its SB3 class; fails early."""
    kinds = {}
    for algo in a.algos:
        spec, cfg = ALGOS[algo], bench_cfg(a, algo)
        ours, theirs = on_policy(cfg), sb3_on_policy(spec.sb3)
        if ours != theirs:
            kind = lambda on: "on-policy" if on else "off-policy"  # noqa: E731
            raise SystemExit(
                f"error: our {algo} is {kind(ours)} (conf/algo/{algo}.yaml's runner) but stable_baselines3."
                f"{spec.sb3} is {kind(theirs)}; allowed: an SB3 class of the same kind in ALGOS."
            )
        shared_hparams(algo, cfg)  # a config the mapping cannot read fails here, before any run
        kinds[algo] = ours
    return kinds
