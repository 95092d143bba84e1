"""Does torch.compile pay on this core? Each hot path eager against compiled, in one process, warm-up included.

    python benchmarks/compile_trial.py [--seconds 2] [--updates 300] [--algos ddpg td3 sac] [--no-write]

The paths issue 36 names, each with the code the pipeline runs (nothing patched: the compiled side is
torch.compile of the same callable, or nn.Module.compile of a second trainer's own networks):
- the LiDAR cast (envs/raycast.py AnalyticCaster.cast, the env step's largest part) at N = 1 and N = 16, beside
  the whole eager env step for scale;
- the actors' forward pass at the rollout's batch (16 envs), PPO's and DDPG's, without grad;
- DDPG's, TD3's and SAC's batch-32 update (actor, critics and targets compiled), two trainers built alike and fed
  the same batches (the same torch seed before each update), so their losses can be compared bit for bit.
Per row: eager and compiled time per call (interleaved rounds, median), the compiled side's warm-up (its first
call, compilation included) and how far its outputs are from eager's (max |difference|; 0 is bit-identical).
Inductor's CPU backend needs a C++ compiler (gcc). Writes the section "compile" of reports/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# a cold inductor cache of our own (removed at exit), so each warm-up is a first compilation, as a fresh machine's
_CACHE = tempfile.TemporaryDirectory(prefix="compile-trial-")
os.environ["TORCHINDUCTOR_CACHE_DIR"] = _CACHE.name

import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package

import envs  # noqa: E402
from benchmarks.common import command_line, machine_line, markdown_table, pin_threads, write_section
from benchmarks.train_profile import warmed  # noqa: E402


def per_call(fn, args, seconds: float) -> float:
    """Seconds per call of fn(*args), over at least `seconds` of calls."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn(*args)
        n += 1
    return (time.perf_counter() - t0) / n


def versus(eager, compiled, args, seconds: float, rounds: int = 3) -> dict:
    """Eager against compiled on the same arguments: warm-up, interleaved timings, largest output difference."""
    t0 = time.perf_counter()
    out_c = compiled(*args)
    warm = time.perf_counter() - t0
    out_e = eager(*args)
    outs = zip(out_e if isinstance(out_e, tuple) else (out_e,), out_c if isinstance(out_c, tuple) else (out_c,),
               strict=True)
    diff = max(float((a.double() - b.double()).abs().max()) for a, b in outs)
    times = [(per_call(eager, args, seconds / 2), per_call(compiled, args, seconds / 2)) for _ in range(rounds)]
    return summary(times, warm, diff)


def summary(times: list[tuple[float, float]], warm: float, diff: float) -> dict:
    """A row's figures: the median (eager, compiled) time over the interleaved rounds, the warm-up, the difference."""
    return {"eager": statistics.median(t[0] for t in times), "compiled": statistics.median(t[1] for t in times),
            "warm": warm, "diff": diff}


def env_rows(seconds: float) -> list[list]:
    rows = []
    cfg = envs.load_env_cfg("turtlebot3_stage2")
    with torch.inference_mode():
        for n in (1, 16):
            env = envs.make(cfg, n, "batched")
            env.reset()
            actions = torch.rand(n, 2, generator=torch.Generator().manual_seed(0)) * 2 - 1
            step = per_call(env.step, (actions,), seconds)
            origins, angles = env.lidar_origins(env.pose), env.beam_world_angles(env.pose)
            cast = env.caster.cast
            r = versus(cast, torch.compile(cast, fullgraph=True, dynamic=False), (origins, angles), seconds)
            rows.append(row(f"LiDAR cast, N = {n} (whole eager env step: {step * 1e6:.0f} µs)", r, 1e6, "µs"))
    return rows


def actor_rows(seconds: float) -> list[list]:
    rows = []
    for algo in ("ppo", "ddpg"):
        trainer, env, _ = warmed(algo, 16, [])
        mlp = trainer.alg.actor.mlp
        obs = env.get_observations()["policy"].clone()
        with torch.no_grad():
            r = versus(mlp, torch.compile(mlp, fullgraph=True, dynamic=False), (obs,), seconds)
        rows.append(row(f"{algo} actor forward, batch 16, no grad", r, 1e6, "µs"))
    return rows


def update_rows(algos: list[str], updates: int) -> list[list]:
    rows = []
    for algo in algos:
        eager, compiled = warmed(algo, 16, [])[0].alg, warmed(algo, 16, [])[0].alg
        for name in ("actor", "critic", "target_actor", "target_critic"):
            if isinstance(getattr(compiled, name, None), torch.nn.Module):
                getattr(compiled, name).compile()

        def update(alg, i):
            torch.manual_seed(i)  # the same batch (and SAC's samples) on both sides
            return tuple(alg.update().values())

        t0 = time.perf_counter()
        update(compiled, 0)
        warm = time.perf_counter() - t0
        update(eager, 0)
        diff, times = 0.0, []
        for r in range(3):
            pair = []
            for alg in (eager, compiled):
                t0 = time.perf_counter()
                outs = [update(alg, 1 + r * updates + i) for i in range(updates)]
                pair.append((time.perf_counter() - t0) / updates)
                if alg is eager:
                    first = outs
            diff = max(diff, *(float((a - b).abs().max()) for x, y in zip(first, outs, strict=True)
                               for a, b in zip(x, y, strict=True)))
            times.append(pair)
        rows.append(row(f"{algo} update, batch 32 ({updates} a round, losses compared)", summary(times, warm, diff),
                        1e3, "ms"))
    return rows


def row(label: str, r: dict, scale: float, unit: str) -> list:
    return [label, f"{r['eager'] * scale:.1f} {unit}", f"{r['compiled'] * scale:.1f} {unit}",
            f"{r['eager'] / r['compiled']:.2f}×", f"{r['warm']:.1f}", "yes" if r["diff"] == 0 else f"no ({r['diff']:.1e})"]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.0, help="timing per side per row")
    ap.add_argument("--updates", type=int, default=300, help="updates per side per round")
    ap.add_argument("--algos", nargs="+", default=["ddpg", "td3", "sac"])
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    a = ap.parse_args(argv)
    pin_threads(1)
    rows = env_rows(a.seconds) + actor_rows(a.seconds) + update_rows(a.algos, a.updates)
    text = "\n".join([
        "## 6. torch.compile on the hot paths: eager against compiled",
        "",
        f"Command: `{command_line()}`  ",
        f"Machine: {machine_line()}; torch.compile with inductor's CPU backend, fullgraph where the path allows.",
        "",
        "Per call, median of 3 interleaved rounds; warm-up is the compiled side's first call (compilation "
        "included, a fresh process: nothing cached from an earlier one is assumed); bit-identical: the outputs "
        "(the update's losses over every round) equal eager's exactly, else the largest difference.",
        "",
        markdown_table(["path", "eager", "compiled", "eager / compiled", "warm-up s", "bit-identical"], rows),
    ])
    print(text)
    if not a.no_write:
        write_section("compile", text, a.report)


if __name__ == "__main__":
    main()
