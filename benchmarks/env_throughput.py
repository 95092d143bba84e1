"""Env throughput: env-steps/s and peak memory of each engine at N in {1, 16, 64, 256, 1024}.

    python benchmarks/env_throughput.py [--sizes 1 16 64 256 1024] [--seconds 2] [--threads 1]
        [--envs turtlebot3_stage2 turtlebot3_stage4]

Each (engine, N) runs in a fresh subprocess so its peak RSS is its own; random actions in [-1, 1]^2,
auto-resets included. Prints a markdown table with the batched / pybullet ratio.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def measure(backend: str, n: int, seconds: float, threads: int, env_name: str = "turtlebot3_stage2") -> dict:
    import torch

    import envs

    torch.set_num_threads(threads)
    env = envs.make(envs.load_env_cfg(env_name), n, backend=backend, seed=0)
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
    ap.add_argument("--worker", nargs=3, metavar=("BACKEND", "N", "ENV"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        backend, n, env_name = args.worker
        print(json.dumps(measure(backend, int(n), args.seconds, args.threads, env_name)))
        return
    rows = {}
    for env_name in args.envs:
        for n in args.sizes:
            for backend in ("pybullet", "batched"):
                cmd = [sys.executable, __file__, "--worker", backend, str(n), env_name, "--seconds",
                       str(args.seconds), "--threads", str(args.threads)]
                out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
                rows[env_name, backend, n] = json.loads(out)
    print(f"torch threads: {args.threads}; {args.seconds:g} s per cell; random actions, auto-reset on\n")
    print("| env | N | pybullet steps/s | batched steps/s | batched / pybullet | pybullet peak RSS MB "
          "| batched peak RSS MB |")
    print("| --- |---:|---:|---:|---:|---:|---:|")
    for env_name in args.envs:
        for n in args.sizes:
            p, b = rows[env_name, "pybullet", n], rows[env_name, "batched", n]
            print(f"| {env_name} | {n} | {p['steps_per_s']:,.0f} | {b['steps_per_s']:,.0f} "
                  f"| {b['steps_per_s'] / p['steps_per_s']:.1f}x | {p['peak_rss_mb']:.0f} | {b['peak_rss_mb']:.0f} |")


if __name__ == "__main__":
    main()
