"""Training throughput per algorithm, and where the time goes: env stepping vs acting vs learning.

    python benchmarks/train_profile.py [--env-steps 40000] [--num-envs 16] [--threads 1]
    python benchmarks/train_profile.py --precision fp32 bf16 --repeats 3    # does train.precision=bf16 pay here?

Runs each algorithm's trainer (the runner its conf/algo/<algo>.yaml names, on the paper config,
batched engine) for about --env-steps env steps after a warm-up, timing env.step and the learning
update through public seams (an env wrapper, and the runner's LogWriter: Perf/learning_time). "act" is the rest: policy forward passes, storage, shaping, bookkeeping.
Beside it, each algorithm's arithmetic floor (benchmarks/floor.py): the matrix products of one further iteration, at
the configured networks, batch and epochs, replayed alone at their own shapes in this process; µs per env step, and
the measured time over it. Writes the section "floor" of reports/benchmarks.md (--no-write: print only).
With several --precision values each (algo, precision) runs --repeats times, interleaved in this one process, and
the last table gives each precision's speed over the first's (median and range over the repeats, each ratio
within one repeat).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package

import envs
from benchmarks.common import command_line, machine_line, markdown_table, spread, write_section
from benchmarks.floor import MatmulLog, replay_seconds
from pipeline import params
from pipeline.precision import PRECISIONS
from pipeline.recorder import EpisodeLog, EpisodeRecorder, PassThrough
from pipeline.train import runner_class


class TimedEnv(PassThrough):
    """The env, with the wall time of its steps added up (a wrapper, as the stage's EpisodeRecorder is)."""

    seconds = 0.0

    def step(self, actions: torch.Tensor):
        t0 = time.perf_counter()
        try:
            return self.env.step(actions)
        finally:
            self.seconds += time.perf_counter() - t0


class LearnTime:
    """A LogWriter (rsl_rl's seam, which the runners' StageLogger writes through): each iteration's update time."""

    def __init__(self, log_dir: str | None = None) -> None:
        self.seconds = 0.0

    def add_scalar(self, key: str, value: float, step: int) -> None:
        if key == "Perf/learning_time":
            self.seconds += value

    def stop(self) -> None:
        pass


def updates(trainer) -> int:
    """Gradient updates so far: the off-policy runner counts them; PPO makes epochs x mini-batches per iteration."""
    if hasattr(trainer, "num_updates"):
        return int(trainer.num_updates)
    return trainer.current_learning_iteration * trainer.alg.num_learning_epochs * trainer.alg.num_mini_batches


def warmed(algo: str, num_envs: int, overrides: list[str], precision: str = "fp32"):
    """The algorithm's trainer on the paper config (batched engine, seed 0), past its warm-up: DDPG's
    random-action phase, one PPO iteration. (trainer, its timed env, its episode log)"""
    cfg = params.config([f"algo={algo}", f"train.num_envs={num_envs}", f"train.precision={precision}", *overrides])
    torch.manual_seed(0)
    env = TimedEnv(envs.make(cfg.env, num_envs, backend=cfg.backend, seed=0))
    log = EpisodeLog()
    trainer = runner_class(cfg).for_stage(EpisodeRecorder(env, log), cfg, "cpu")
    while log.env_steps < int(cfg.algo.get("num_warmup_steps", 0)) + 2000:
        trainer.advance()
    return trainer, env, log


def profile(algo: str, env_steps: int, num_envs: int, overrides: list[str], precision: str = "fp32") -> dict:
    trainer, env, log = warmed(algo, num_envs, overrides, precision)
    trainer.logger.log_into({"class_name": "benchmarks.train_profile:LearnTime"})
    env.seconds, start_updates = 0.0, updates(trainer)
    start_steps, t0 = log.env_steps, time.perf_counter()
    while log.env_steps - start_steps < env_steps:
        trainer.advance()
    wall = time.perf_counter() - t0
    steps, learn, n = log.env_steps - start_steps, trainer.logger.sink.seconds, updates(trainer) - start_updates
    act = wall - env.seconds - learn
    return {"algo": algo, "precision": precision, "steps_per_s": steps / wall, "wall": wall, "env": env.seconds / wall,
            "act": act / wall, "learn": learn / wall, "updates": n, "ms_per_update": 1e3 * learn / max(n, 1),
            **floor(trainer, log)}


def floor(trainer, log: EpisodeLog) -> dict:
    """The trainer's arithmetic floor per env step: one more iteration with its matrix products recorded
    (benchmarks/floor.py), those products replayed alone on this core, over the env steps that iteration made.
    paper_speedup.py prices the default pipeline's env steps with it: floor(*warmed(algo, ...)[::2])."""
    before = log.env_steps
    with MatmulLog() as products:
        trainer.advance()
    steps = log.env_steps - before
    seconds = replay_seconds(products.calls)
    return {"mflop_per_step": products.flops / steps / 1e6, "floor_us": 1e6 * seconds / steps,
            "gflops": products.flops / seconds / 1e9}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env-steps", type=int, default=40000)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--algos", nargs="+", default=["ppo", "ddpg"])
    ap.add_argument("--precision", nargs="+", default=["fp32"], choices=sorted(PRECISIONS),
                    help="train.precision values to compare (the first is the ratios' baseline)")
    ap.add_argument("--repeats", type=int, default=1, help="interleaved rounds of every (algo, precision)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. shaping=none")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rounds = [[profile(a, args.env_steps, args.num_envs, args.overrides, p) for a in args.algos for p in args.precision]
              for _ in range(max(args.repeats, 1))]
    rows = []
    for r in (r for rs in rounds for r in rs):
        us = 1e6 / r["steps_per_s"]
        rows.append([r["algo"], r["precision"], f"{r['steps_per_s']:,.0f}", f"{r['env']:.0%}", f"{r['act']:.0%}",
                     f"{r['learn']:.0%}", r["updates"], f"{r['ms_per_update']:.2f}", f"{r['mflop_per_step']:.2f}",
                     f"{r['gflops']:.1f}", f"{r['floor_us']:.0f}", f"{us:.0f}", f"{us / r['floor_us']:.2f}"])
    text = [
        "## 5. Training against its arithmetic floor, per algorithm",
        "",
        f"Command: `{command_line()}`  ",
        f"Machine: {machine_line()}.",
        "",
        f"Paper config{' + ' + ' '.join(args.overrides) if args.overrides else ''}, {args.num_envs} batched envs, "
        f"torch threads {args.threads}, ~{args.env_steps:,} env steps per row after the warm-up, {len(rounds)} "
        "round(s). Env step, act and learn: shares of the measured wall time. The floor (benchmarks/floor.py): the "
        "matrix products one further iteration ran (acting, the update's forward and backward, the targets), each "
        "distinct shape replayed alone on this core, over that iteration's env steps; measured ÷ floor is how far "
        "the trainer runs above its arithmetic.",
        "",
        markdown_table(["algo", "precision", "env-steps/s", "env step", "act (forward, storage)", "learn (update)",
                        "updates", "ms / update", "MFLOP / env step", "matmul GFLOP/s at its shapes",
                        "floor µs / env step", "measured µs / env step", "measured ÷ floor"], rows),
    ]
    if len(args.precision) > 1:
        base, ratio_rows = args.precision[0], []
        for a in args.algos:
            for p in args.precision[1:]:
                pairs = [({r["precision"]: r for r in rs if r["algo"] == a}) for rs in rounds]
                speed = [x[p]["steps_per_s"] / x[base]["steps_per_s"] for x in pairs]
                update = [x[base]["ms_per_update"] / x[p]["ms_per_update"] for x in pairs]
                ratio_rows.append([a, p, spread(speed), spread(update)])
        text += ["", markdown_table(["algo", "precision", f"env-steps/s over {base}", f"update time, {base} over it"],
                                    ratio_rows)]
    print("\n".join(text))
    if not args.no_write:
        write_section("floor", "\n".join(text), args.report)


if __name__ == "__main__":
    main()
