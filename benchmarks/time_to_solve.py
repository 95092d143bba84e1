"""Time to 90% evaluated success: our best preset per algorithm against SB3's best on its fastest path.

    python benchmarks/time_to_solve.py [--algos ppo ddpg td3 sac | all] [--target 0.9] [--seeds 1]
        [--cap [ALGO=]SECONDS ...] [--json out.json]

train_vs_sb3.py holds both sides to the same hyper-parameters, so both pay the same update and the ratio is
bounded by the env's share of the loop. Here each side may pick its own settings: anything that keeps the
paper's task (world, reward, networks, algorithm), i.e. env count, rollout / batch shape and torch threads.
Both sides get the same search, the candidates of PRESETS (one Hydra override list each, which SB3 reads
through train_vs_sb3's mapping, so a candidate means the same numbers on both sides), and each side's best
is its fastest candidate to the target. Both run the batched VecEnv: ours directly, SB3 through its VecEnv
adapter (envs/sb3.py), its fastest path for this env.

Every run is train_vs_sb3.py's time-to-solve worker (same clock, evaluation excluded, start-up apart; the
same deterministic-policy evaluation on the same episodes for both sides), candidate by candidate, ours
then SB3, seeds 0..S-1. Writes the section "solve" of reports/benchmarks.md (`--section` another one, so
invocations for different algorithms stand side by side, each with its own command).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks import train_vs_sb3
from benchmarks.common import command_line, machine_line, markdown_table, median, run_worker, write_section
from envs.config import CONF_DIR
from pipeline.tracking import flatten


@dataclass(frozen=True)
class Preset:
    """One candidate setting, the same on both sides."""

    name: str
    num_envs: int
    overrides: tuple[str, ...] = ()
    """Hydra overrides of our config; SB3 gets the same numbers through train_vs_sb3's mapping."""
    threads: int = 1
    """torch threads of the worker (this machine has 2 cores)."""

    def describe(self) -> str:
        parts = [f"{self.num_envs} envs", *self.overrides, f"{self.threads} thread" + "s" * (self.threads > 1)]
        return ", ".join(parts)


# PPO: the paper's 16 x 256 rollout, the same 4,096 transitions per update from 64 envs x 64 steps (the env
# part of the loop shrinks 4x on a batched engine), and that on both cores.
_PPO = (
    Preset("paper", 16),
    Preset("wide", 64, ("algo.num_steps_per_env=65",)),
    Preset("wide-2t", 64, ("algo.num_steps_per_env=65",), threads=2),
)
# Off-policy: the paper's 16 envs with batch 32 and one update per vector step; 64 envs with batch 128 (the same
# two replays per transition, in 4x fewer, larger updates).
_OFF = (
    Preset("paper", 16),
    Preset("wide", 64, ("algo.algorithm.batch_size=128",)),
)


def preset_keys(experiment: str) -> tuple[str, ...]:
    """The algo keys conf/experiment/<experiment>.yaml sets, as overrides: a candidate that is that preset."""
    doc = yaml.safe_load((CONF_DIR / "experiment" / f"{experiment}.yaml").read_text())
    return tuple(f"{k}={v}" for k, v in flatten(doc["algo"], "algo.").items())


# TD3 also at experiment=td3_tuned's two keys (2 critic steps per vector step, exploration N(0, 0.2)), which
# SB3 reads as gradient_steps=2 and a N(0, 0.2) action noise: the setting that learns within 1000 episodes
PRESETS: dict[str, tuple[Preset, ...]] = {
    "ppo": _PPO, "ddpg": _OFF, "td3": (*_OFF, Preset("tuned", 16, preset_keys("td3_tuned"))), "sac": _OFF,
}
CAPS = {"ppo": 120.0, "ddpg": 180.0, "td3": 180.0, "sac": 180.0}
AIM = 10.0  # the aim: ours reaches the target >= 10x sooner


def worker_argv(a: argparse.Namespace, side: str, algo: str, preset: Preset, seed: int, store: Path) -> list[str]:
    """train_vs_sb3's time-to-solve worker for one side, algo, candidate and seed."""
    ns = argparse.Namespace(
        **{**vars(a), "num_envs": preset.num_envs, "override": [*a.override, *preset.overrides],
           "steps": {algo: 0}, "cap": {algo: a.cap[algo]}, "sb3_backend": "batched", "shaping": "none"}
    )
    return [*train_vs_sb3.worker_argv(ns, side, algo, seed, "solve", store), "--threads", str(preset.threads)]


def run(a: argparse.Namespace, store: Path) -> dict[str, list[dict[str, Any]]]:
    """Every run: per algo, a list of results tagged with side, candidate and seed."""
    out: dict[str, list[dict[str, Any]]] = {}
    for algo in a.algos:
        for preset in PRESETS[algo]:
            for seed in range(a.seeds):
                for side in ("ours", "sb3"):
                    r = run_worker(
                        worker_argv(a, side, algo, preset, seed, store),
                        timeout=a.cap[algo] + 300,
                        inprocess=train_vs_sb3.main if a.inprocess else None,
                    )
                    r.update(side=side, algo=algo, preset=preset.name, seed=seed)
                    out.setdefault(algo, []).append(r)
                    t = r.get("reached") and r["reached"]["t"]
                    print(f"  {algo:4s} {preset.name:8s} {side:4s} seed {seed}: "
                          + (r["error"] if "error" in r else f"{t:.1f} s" if t else f"not reached ({r['stop']})"),
                          file=sys.stderr)
    return out


def of(runs: list[dict[str, Any]], side: str, preset: Preset) -> list[dict[str, Any]]:
    """The runs of one side and candidate (its seeds)."""
    return [r for r in runs if r["side"] == side and r["preset"] == preset.name]


def solve_time(runs: list[dict[str, Any]]) -> float | None:
    """A candidate's time to the target: the median over its seeds, None if any seed did not reach it."""
    times = [r["reached"]["t"] if "error" not in r and r["reached"] else None for r in runs]
    return None if not times or None in times else median(times)


def best(runs: list[dict[str, Any]], side: str, presets: tuple[Preset, ...]) -> tuple[Preset | None, float | None]:
    """The side's fastest candidate to the target (None when no candidate reached it on every seed)."""
    timed = [(solve_time(of(runs, side, p)), p) for p in presets]
    timed = [(t, p) for t, p in timed if t is not None]
    if not timed:
        return None, None
    t, p = min(timed, key=lambda x: x[0])
    return p, t


def cell(rs: list[dict[str, Any]], cap: float) -> str:
    t = solve_time(rs)
    if t is not None:
        steps = median([r["reached"]["env_steps"] for r in rs])
        return f"{t:.1f} s ({steps:,.0f} steps)"
    errors = [r["error"] for r in rs if "error" in r]
    if errors:
        return f"failed: {errors[0]}"
    top = max((e[3] for r in rs for e in r["evals"]), default=float("nan"))
    return f"not reached in {cap:.0f} s (best {top:.0%})"


def tables(a: argparse.Namespace, results: dict[str, list[dict[str, Any]]]) -> tuple[str, str]:
    """(every candidate on both sides, best against best per algo)."""
    rows, summary = [], []
    for algo, runs in results.items():
        label, presets, cap = train_vs_sb3.ALGOS[algo].label, PRESETS[algo], a.cap[algo]
        for p in presets:
            rows.append([label, p.name, p.describe(), cell(of(runs, "ours", p), cap), cell(of(runs, "sb3", p), cap)])
        (po, to), (ps, ts) = best(runs, "ours", presets), best(runs, "sb3", presets)
        floor = max(to or 0.0, 0.01)  # times are rounded to 10 ms
        if to is not None and ts is not None:
            ratio, verdict = f"{ts / floor:.2f}", "met" if ts / floor >= AIM else "missed"
        elif to is not None:
            ratio, verdict = f"> {cap / floor:.2f}", "met" if cap / floor >= AIM else "not resolved (SB3 capped)"
        else:
            ratio, verdict = "–", "missed (ours not reached)"
        summary.append([
            label,
            f"{po.name}: {to:.1f} s" if po else f"not reached in {cap:.0f} s",
            f"{ps.name}: {ts:.1f} s" if ps else f"not reached in {cap:.0f} s",
            ratio, f"≥ {AIM:g}×", verdict,
        ])
    every = markdown_table(
        ["algo", "candidate", "settings (both sides)", f"ours: time to {a.target:.0%}", f"SB3: time to {a.target:.0%}"],
        rows, "lllrr",
    )
    head = ["algo", "ours: best", "SB3: best", "SB3 / ours time", "aim", "verdict"]
    return every, markdown_table(head, summary)


NOTE = (
    "Training wall time (evaluation excluded, start-up apart) until the first evaluation at ≥ {target:.0%}: the "
    "deterministic policy, {episodes} single-goal episodes on the batched engine, the same seed for every "
    "evaluation of both sides, every {every:,} training env steps. A candidate's time is the median over seeds "
    "0..{last} and counts only if every seed reached the target within its cap ({caps}). shaping=none on our "
    "side (SB3 has no Lyapunov shaping). SB3: the batched engine through its VecEnv adapter (envs.sb3."
    "Sb3NavVecEnv: all envs in one step, as ours)."
)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", nargs="+", default=["all"], choices=[*PRESETS, "all"])
    ap.add_argument("--target", type=float, default=0.9, help="evaluated success rate to reach")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per candidate and side")
    ap.add_argument("--cap", nargs="+", default=[], metavar="[ALGO=]SECONDS",
                    help="training cap per run, s (default " + ", ".join(f"{k}={v:g}" for k, v in CAPS.items()) + ")")
    ap.add_argument("--eval-every", type=int, default=8192, help="training env steps between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--override", action="append", default=[], help="extra Hydra override for every run")
    ap.add_argument("--json", type=Path, help="also write every run's raw result here")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument("--section", default="solve",
                    help="report section to write (one per invocation: e.g. solve for PPO/DDPG, solve-td3-sac)")
    ap.add_argument("--inprocess", action="store_true", help="run the workers in this process (smoke tests)")
    a = ap.parse_args(argv)
    if a.seeds < 1:
        ap.error(f"--seeds {a.seeds}: allowed: an integer >= 1 (seeds per candidate and side)")
    a.algos = list(dict.fromkeys(n for x in a.algos for n in (PRESETS if x == "all" else [x])))
    a.cap = train_vs_sb3.per_algo(ap, "--cap", a.cap, CAPS, float, 0)
    a.eval_backend = "batched"
    missing = set(a.algos) - set(train_vs_sb3.ALGOS)
    if missing:
        raise SystemExit(f"error: --algos {sorted(missing)} have presets but no row in train_vs_sb3.ALGOS.")
    t0 = time.perf_counter()
    store_dir = Path(tempfile.mkdtemp(prefix="bench-mlflow-"))
    try:
        results = run(a, store_dir / "mlflow.db")
    finally:
        shutil.rmtree(store_dir, ignore_errors=True)
    every, summary = tables(a, results)
    caps = ", ".join(f"{train_vs_sb3.ALGOS[x].label} {a.cap[x]:.0f} s" for x in a.algos)
    text = "\n".join([
        f"## 4. Time to {a.target:.0%} evaluated success, each side's best settings: "
        + " / ".join(train_vs_sb3.ALGOS[x].label for x in a.algos),
        "",
        f"Command: `{command_line()}` ({time.perf_counter() - t0:.0f} s)  ",
        f"Machine: {machine_line()}.",
        "",
        NOTE.format(target=a.target, episodes=a.eval_episodes, every=a.eval_every, last=a.seeds - 1, caps=caps),
        "",
        summary,
        "",
        "Every candidate (the same search on both sides):",
        "",
        every,
        "",
    ])
    print(text)
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    if not a.no_write:
        write_section(a.section, text, a.report)


if __name__ == "__main__":
    main()
