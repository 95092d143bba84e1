"""Env throughput: env-steps/s and peak memory of each engine at N in {1, 16, 64, 256, 1024}.

    python benchmarks/env_throughput.py [--sizes 1 16 64 256 1024] [--seconds 2] [--threads 1]
        [--envs turtlebot3_stage2 turtlebot3_stage4] [--collision convex mesh]

`--collision` lists the pybullet engine's collision forms to measure (env.pybullet.collision: convex, the
default, or mesh); each adds its own pybullet cells, the batched engine is measured once.

Each (engine, N) runs in a fresh subprocess so its peak RSS is its own; random actions in [-1, 1]^2,
auto-resets included. Prints a markdown table with the batched / pybullet ratio.

With N = 1 among the sizes, a second table has the single-env path, one env stepped one numpy action at a time
(what a CleanRL-style single-env loop does): the gymnasium wrapper (`gymnasium.make("lyapnav/TurtleBot3Stage2-v0",
env=..., backend=...)`, reset by the caller when an episode ends) on each engine, against the vectorised env at
N = 1 on the same engine (the core it steps), measured in the same invocation.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


# the single-env path at N = 1: (worker kind, engine, row label)
SINGLE = [
    ("gym", "batched", "gym wrapper (batched)"),
    ("gym", "pybullet", "gym wrapper (pybullet)"),
]


def env_cfg(env_name: str, collision: str):
    """conf/env/<env_name>.yaml with env.pybullet.collision set."""
    import envs

    cfg = envs.load_env_cfg(env_name)
    cfg.pybullet.collision = collision
    return cfg


def measure_single(kind: str, backend: str, seconds: float, threads: int, env_name: str,
                   collision: str = "convex") -> dict:
    """env-steps/s of one env stepped one numpy action at a time: the gym wrapper (kind "gym")."""
    import gymnasium
    import numpy as np
    import torch
    from omegaconf import OmegaConf

    import envs  # noqa: F401  (registers the gym id)

    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(64)]
    cfg = env_cfg(env_name, collision)
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", cfg=OmegaConf.to_container(cfg), backend=backend)
    env.reset(seed=0)

    def step(a):
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:  # a gymnasium user resets (to the episode the core auto-reset to)
            env.reset()

    for a in actions[:8]:  # warm-up
        step(a)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step(actions[steps % 64])
        steps += 1
    wall = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"backend": f"{kind}:{backend}", "n": 1, "steps_per_s": steps / wall, "peak_rss_mb": rss_mb}


def measure(backend: str, n: int, seconds: float, threads: int, env_name: str = "turtlebot3_stage2",
            collision: str = "convex") -> dict:
    import torch

    import envs

    if ":" in backend:  # "gym:<engine>"
        kind, engine = backend.split(":")
        return measure_single(kind, engine, seconds, threads, env_name, collision)
    torch.set_num_threads(threads)
    env = envs.make(env_cfg(env_name, collision), n, backend=backend, seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand(n, 2, generator=gen) * 2 - 1 for _ in range(64)]
    with torch.inference_mode():
        for a in actions[:8]:  # warm-up
            env.step(a)
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            env.step(actions[steps % 64])
            steps += 1
        wall = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"backend": backend, "n": n, "steps_per_s": steps * n / wall, "peak_rss_mb": rss_mb}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 = one core)")
    ap.add_argument("--envs", nargs="+", default=["turtlebot3_stage2"], help="env configs (conf/env/) to measure")
    ap.add_argument("--collision", nargs="+", default=["convex"], choices=["convex", "mesh"],
                    help="pybullet collision forms to measure (env.pybullet.collision)")
    ap.add_argument("--worker", nargs=4, metavar=("BACKEND", "N", "ENV", "COLLISION"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        backend, n, env_name, collision = args.worker
        print(json.dumps(measure(backend, int(n), args.seconds, args.threads, env_name, collision)))
        return
    rows = {}
    for env_name in args.envs:
        for n in args.sizes:
            # (backend, collision): the batched engine has no collision forms, measured once
            cells = [("batched", "convex"), *(("pybullet", c) for c in args.collision)]
            if n == 1:
                cells += [(f"{kind}:{engine}", c) for kind, engine, _ in SINGLE
                          for c in (args.collision if engine == "pybullet" else ["convex"])]
            for backend, collision in cells:
                cmd = [sys.executable, __file__, "--worker", backend, str(n), env_name, collision, "--seconds",
                       str(args.seconds), "--threads", str(args.threads)]
                proc = subprocess.run(cmd, capture_output=True, text=True)
                if proc.returncode != 0:
                    raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
                rows[env_name, backend, collision, n] = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"torch threads: {args.threads}; {args.seconds:g} s per cell; random actions, auto-reset on\n")
    print("| env | N | pybullet collision | pybullet steps/s | batched steps/s | batched / pybullet "
          "| pybullet peak RSS MB | batched peak RSS MB |")
    print("| --- |---:| --- |---:|---:|---:|---:|---:|")
    for env_name in args.envs:
        for n in args.sizes:
            b = rows[env_name, "batched", "convex", n]
            for c in args.collision:
                p = rows[env_name, "pybullet", c, n]
                print(f"| {env_name} | {n} | {c} | {p['steps_per_s']:,.0f} | {b['steps_per_s']:,.0f} "
                      f"| {b['steps_per_s'] / p['steps_per_s']:.1f}x | {p['peak_rss_mb']:.0f} "
                      f"| {b['peak_rss_mb']:.0f} |")
    if 1 in args.sizes:
        print("\nOne env stepped one action at a time (N = 1); x: against the vectorised env at N = 1 on the "
              "same engine, above\n")
        print("| env | path | steps/s | vs vectorised N = 1 | peak RSS MB |")
        print("| --- | --- |---:|---:|---:|")
        for env_name in args.envs:
            for kind, engine, label in SINGLE:
                for c in args.collision if engine == "pybullet" else ["convex"]:
                    r, base = rows[env_name, f"{kind}:{engine}", c, 1], rows[env_name, engine, c, 1]
                    name = label if engine != "pybullet" else label.replace("pybullet", f"pybullet, {c}")
                    print(f"| {env_name} | {name} | {r['steps_per_s']:,.0f} "
                          f"| {r['steps_per_s'] / base['steps_per_s']:.1f}x | {r['peak_rss_mb']:.0f} |")


if __name__ == "__main__":
    main()
