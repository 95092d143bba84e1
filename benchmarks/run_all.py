"""The whole benchmark suite in one invocation, so the machine's noise of the day hits every table alike.

    python benchmarks/run_all.py [--quick] [--full-repro]

Runs, in order, each writing its section of reports/benchmarks.md:
1. benchmarks/env_vs_gym.py     our engines vs SB3 stepping them through its VecEnv adapter
2. benchmarks/train_vs_sb3.py   our PPO / DDPG vs SB3's, throughput (A/B pairs) and time to 80% success
3. benchmarks/paper_speedup.py  the paper reproduction vs simulated real time: two fresh paper runs (PPO
                                and DDPG with Lyapunov shaping, seed 0); `--quick` trains 100-episode runs
Full: about 30 min on an idle 2-core machine; `--quick`: about 10 min.
`--full-repro` times the whole default `dvc repro` instead (4 variants x 10 seeds, profiled: ~25 min).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short budgets in every script")
    ap.add_argument("--full-repro", action="store_true", help="time the whole default `dvc repro`, profiled")
    a = ap.parse_args()
    quick = ["--quick"] if a.quick else []
    # a train stage runs all ten seeds of its variant: the default times two fresh paper runs instead
    paper = ["--train", *quick]
    if a.full_repro:
        paper = ["--full-repro"]
    steps = [("env_vs_gym.py", quick), ("train_vs_sb3.py", quick), ("paper_speedup.py", paper)]
    t0 = time.perf_counter()
    for script, args in steps:
        cmd = [sys.executable, str(HERE / script), *args]
        print(f"$ python benchmarks/{script} {' '.join(args)}".rstrip(), file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True)
    print(f"suite done in {time.perf_counter() - t0:.0f} s; tables in reports/benchmarks.md", file=sys.stderr)


if __name__ == "__main__":
    main()
