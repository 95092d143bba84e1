"""Training throughput per algorithm, and where the time goes: env stepping vs acting vs learning.

    python benchmarks/train_profile.py [--env-steps 40000] [--num-envs 16] [--threads 1]

Runs each algorithm's trainer (the runner its conf/algo/<algo>.yaml names, on the paper config,
batched engine) for about --env-steps env steps after a warm-up, timing env.step and the learning
update with wrappers. "act" is the rest: policy forward passes, storage, shaping, bookkeeping.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

import envs
from pipeline.recorder import EpisodeLog, EpisodeRecorder
from pipeline.train import runner_class

ROOT = Path(__file__).resolve().parents[1]


class Clock:
    """Accumulates the wall time of calls to one function."""

    def __init__(self, fn):
        self.fn, self.seconds, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0
            self.calls += 1


def profile(algo: str, env_steps: int, num_envs: int, overrides: list[str]) -> dict:
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"algo={algo}", f"train.num_envs={num_envs}", *overrides])
    torch.manual_seed(0)
    env = envs.make(cfg.env, num_envs, backend=cfg.backend, seed=0)
    log = EpisodeLog()
    trainer = runner_class(cfg).for_stage(EpisodeRecorder(env, log), cfg, "cpu")
    # warm-up: past DDPG's random-action phase, and one PPO iteration
    while log.env_steps < int(cfg.algo.get("num_warmup_steps", 0)) + 2000:
        trainer.advance()
    env_clock = Clock(env.step)
    env.step = env_clock
    update_clock = Clock(trainer.alg.update)
    trainer.alg.update = update_clock
    start_steps, t0 = log.env_steps, time.perf_counter()
    while log.env_steps - start_steps < env_steps:
        trainer.advance()
    wall = time.perf_counter() - t0
    steps = log.env_steps - start_steps
    act = wall - env_clock.seconds - update_clock.seconds
    return {"algo": algo, "steps_per_s": steps / wall, "wall": wall, "env": env_clock.seconds / wall,
            "act": act / wall, "learn": update_clock.seconds / wall, "updates": update_clock.calls,
            "ms_per_update": 1e3 * update_clock.seconds / max(update_clock.calls, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env-steps", type=int, default=40000)
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--algos", nargs="+", default=["ppo", "ddpg"])
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. shaping=none")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rows = [profile(a, args.env_steps, args.num_envs, args.overrides) for a in args.algos]
    print(f"paper config, {args.num_envs} batched envs, torch threads {args.threads}, ~{args.env_steps} env steps each\n")
    print("| algo | env-steps/s | env step | act (forward, storage) | learn (update) | updates | ms / update |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['algo']} | {r['steps_per_s']:,.0f} | {r['env']:.0%} | {r['act']:.0%} | {r['learn']:.0%} "
              f"| {r['updates']} | {r['ms_per_update']:.2f} |")


if __name__ == "__main__":
    main()
