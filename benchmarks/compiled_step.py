"""The compiled step (envs/step_kernel.py) beside eager, in one process: steps/s, warm-up, and how far apart.

    python benchmarks/compiled_step.py [--seconds 3] [--rounds 3] [--envs turtlebot3_stage2 turtlebot3_stage4]
        [--agree 2000] [--no-write] [--report F]

Per world, each path eager against `compile=True`, interleaved round by round (the machine's drift hits both):
- `gymnasium.make("lyapnav/TurtleBot3Stage2-v0", env=...)`, one numpy action at a time, the caller resetting when
  an episode ends (a CleanRL-style single-env loop): steps/s;
- the VecEnv step (`envs.make(cfg, N)`, torch actions, in inference mode as rsl_rl's rollout steps it) at N = 1 and
  N = 16: µs per vector step;
- `gymnasium.make_vec(..., num_envs=16, vectorization_mode="vector_entry_point")`: env-steps/s.
Random actions in [-1, 1]^2, auto-resets included. Warm-up: the first build of a world's kernel from a cold cache
(torch.export, inductor, gcc: a fresh cache of our own, removed at exit) and a later env's load of it. Agreement:
eager and compiled envs stepped in lockstep with the same actions, the largest |observation difference| and whether
every done, goal and collision fell on the same step. Writes the section "compiled_step" of reports/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# cold caches of our own (removed at exit): each world's first build is a first compilation, as a fresh machine's
_CACHE = tempfile.TemporaryDirectory(prefix="compiled-step-")
os.environ["LYAPNAV_CACHE"] = str(Path(_CACHE.name) / "lyapnav")
os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(Path(_CACHE.name) / "inductor")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package

import envs  # noqa: E402
from benchmarks.common import command_line, machine_line, markdown_table, pin_threads, write_section  # noqa: E402

GYM_ID = "lyapnav/TurtleBot3Stage2-v0"


def gym_rate(env, actions: np.ndarray, seconds: float) -> float:
    """Steps/s of a gymnasium env over `seconds` (whole batches of 100 steps): a single env is reset by the caller
    when its episode ends, a vector env resets its own envs in the same step."""
    n, t0 = 0, time.perf_counter()
    while n == 0 or time.perf_counter() - t0 < seconds:
        for i in range(100):
            _, _, terminated, truncated, _ = env.step(actions[(n + i) % len(actions)])
            if np.ndim(terminated) == 0 and (terminated or truncated):
                env.reset()
        n += 100
    return n / (time.perf_counter() - t0)


def vec_us(env, actions: torch.Tensor, seconds: float) -> float:
    """µs per vector step of a NavVecEnv over `seconds`, in inference mode."""
    n, t0 = 0, time.perf_counter()
    with torch.inference_mode():
        while n == 0 or time.perf_counter() - t0 < seconds:
            for i in range(100):
                env.step(actions[(n + i) % len(actions)])
            n += 100
    return (time.perf_counter() - t0) / n * 1e6


def interleaved(measure, sides: dict, seconds: float, rounds: int) -> dict[str, list[float]]:
    """measure(side) for each side, `rounds` times in turn."""
    out: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(rounds):
        for k, side in sides.items():
            out[k].append(measure(side, seconds))
    return out


def ratio_cell(fast: list[float], slow: list[float]) -> str:
    """The median of the per-round ratios fast/slow, with their range."""
    r = [f / s for f, s in zip(fast, slow, strict=True)]
    return f"{statistics.median(r):.2f}× ({min(r):.2f}–{max(r):.2f})"


def agreement(cfg, n: int, steps: int) -> tuple[float, bool, int]:
    """Lockstep eager and compiled at N = n for `steps` steps: max |obs difference|, every end on the same step,
    episodes ended."""
    eager, fast = envs.make(cfg, n, seed=0), envs.make(cfg, n, seed=0, compile=True)
    g = torch.Generator().manual_seed(1)
    worst, same, ended = 0.0, True, 0
    with torch.inference_mode():
        eager.reset(), fast.reset()
        for _ in range(steps):
            a = torch.rand(n, 2, generator=g) * 2 - 1
            te, _, de, xe = eager.step(a)
            tc, _, dc, xc = fast.step(a)
            same &= bool(torch.equal(de, dc) and torch.equal(xe["goal_reached"], xc["goal_reached"])
                         and torch.equal(xe["collision"], xc["collision"]))
            worst = max(worst, float((te["policy"] - tc["policy"]).abs().max()))
            ended += int(de.sum())
    return worst, same, ended


def world_rows(name: str, seconds: float, rounds: int, agree: int) -> tuple[list[list], list[list]]:
    cfg = envs.load_env_cfg(name)
    warm = []
    for n in (1, 16):
        t0 = time.perf_counter()
        envs.make(cfg, n, compile=True)
        built = time.perf_counter() - t0
        t0 = time.perf_counter()
        envs.make(cfg, n, compile=True)
        warm.append([name, n, f"{built:.1f}", f"{time.perf_counter() - t0:.2f}"])
    rng = np.random.default_rng(0)
    rows = []

    gyms = {k: gymnasium.make(GYM_ID, env=name, compile=k == "compiled") for k in ("eager", "compiled")}
    for e in gyms.values():
        e.reset(seed=0)
    acts = rng.uniform(-1, 1, (64, 2)).astype(np.float32)
    r = interleaved(lambda e, s: gym_rate(e, acts, s), gyms, seconds, rounds)
    rows.append([name, "gymnasium.make, N = 1 (steps/s)", f"{statistics.median(r['eager']):,.0f}",
                 f"{statistics.median(r['compiled']):,.0f}", ratio_cell(r["compiled"], r["eager"])])

    for n in (1, 16):
        vecs = {k: envs.make(cfg, n, seed=0, compile=k == "compiled") for k in ("eager", "compiled")}
        acts_t = torch.from_numpy(rng.uniform(-1, 1, (64, n, 2)).astype(np.float32))
        r = interleaved(lambda e, s: vec_us(e, acts_t, s), vecs, seconds, rounds)
        rows.append([name, f"VecEnv step, N = {n} (µs per vector step)", f"{statistics.median(r['eager']):.0f}",
                     f"{statistics.median(r['compiled']):.0f}", ratio_cell(r["eager"], r["compiled"])])

    vg = {k: gymnasium.make_vec(GYM_ID, num_envs=16, vectorization_mode="vector_entry_point", env=name,
                                compile=k == "compiled") for k in ("eager", "compiled")}
    for e in vg.values():
        e.reset(seed=0)
    acts16 = rng.uniform(-1, 1, (64, 16, 2)).astype(np.float32)
    r = interleaved(lambda e, s: 16 * gym_rate(e, acts16, s), vg, seconds, rounds)
    rows.append([name, "gymnasium.make_vec, N = 16 (env-steps/s)", f"{statistics.median(r['eager']):,.0f}",
                 f"{statistics.median(r['compiled']):,.0f}", ratio_cell(r["compiled"], r["eager"])])

    for n in (1, 16):
        worst, same, ended = agreement(cfg, n, agree)
        warm[n == 16] += [f"{worst:.1e}", "yes" if same else "no", ended]
    return rows, warm


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="timing per side per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--envs", nargs="+", default=["turtlebot3_stage2", "turtlebot3_stage4"])
    ap.add_argument("--agree", type=int, default=2000, help="lockstep steps for the agreement columns")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    a = ap.parse_args(argv)
    pin_threads(1)
    rows, warm = [], []
    for name in a.envs:
        r, w = world_rows(name, a.seconds, a.rounds, a.agree)
        rows += r
        warm += w
    text = "\n".join([
        "## 7. The compiled step (envs/step_kernel.py): eager against `compile=True`",
        "",
        f"Command: `{command_line()}`  ",
        f"Machine: {machine_line()}; AOTInductor (torch.export of NavVecEnv.advance, gcc).",
        "",
        f"Median of {a.rounds} interleaved rounds of {a.seconds:g} s a side; the ratio is compiled over eager "
        "(median of the per-round ratios, their range), in speed. Random actions, auto-resets included.",
        "",
        markdown_table(["world", "path", "eager", "compiled", "speed-up"], rows),
        "",
        f"Warm-up: the first build of a world's kernel at that N from a cold cache, then another env's load of it. "
        f"Agreement: {a.agree} lockstep steps, eager and compiled envs given the same actions: the largest "
        "|observation difference| and whether every done, goal and collision fell on the same step.",
        "",
        markdown_table(["kernel of", "N", "build s", "load s", "max obs diff", "same ends", "episodes ended"], warm),
    ])
    print(text)
    if not a.no_write:
        write_section("compiled_step", text, a.report)


if __name__ == "__main__":
    main()
