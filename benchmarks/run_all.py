"""The whole benchmark suite in one invocation, so the machine's noise of the day hits every table alike.

    python benchmarks/run_all.py [--quick] [--full-repro]

Runs, in order, each writing its section of reports/benchmarks.md:
1. benchmarks/env_vs_gym.py     our engines vs SB3's DummyVecEnv over our gym wrapper
2. benchmarks/train_vs_sb3.py   our PPO / DDPG vs SB3's, throughput (A/B pairs) and time to 80% success
3. benchmarks/paper_speedup.py  the paper reproduction vs simulated real time: `dvc repro --force` of
                                the paper's PPO and DDPG with Lyapunov shaping, seed 0 (params, build_world,
                                2 train, 2 evaluate stages) in a copy of the work tree, the other stages of
                                the default pipeline priced from those; `--quick` trains 100-episode runs
Full: about 30 min on an idle 2-core machine; `--quick`: about 10 min.
`--full-repro` times the whole default `dvc repro` instead (12 train + 12 evaluate stages: about an hour).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the paper's two algorithms with its shaping, one seed (their upstream params stage runs too), and
# build_world, which no train stage depends on: every kind of stage but report gets measured
PAPER_TARGETS = ["build_world", "evaluate@ppo-lyapunov-0", "evaluate@ddpg-lyapunov-0"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short budgets in every script")
    ap.add_argument("--full-repro", action="store_true", help="time the whole default `dvc repro --force`")
    a = ap.parse_args()
    quick = ["--quick"] if a.quick else []
    paper = ["--repro", "--targets", *PAPER_TARGETS]
    if a.full_repro:
        paper = ["--repro"]
    elif a.quick:
        paper = ["--train", "--quick"]
    steps = [("env_vs_gym.py", quick), ("train_vs_sb3.py", quick), ("paper_speedup.py", paper)]
    t0 = time.perf_counter()
    for script, args in steps:
        cmd = [sys.executable, str(HERE / script), *args]
        print(f"$ python benchmarks/{script} {' '.join(args)}".rstrip(), file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True)
    print(f"suite done in {time.perf_counter() - t0:.0f} s; tables in reports/benchmarks.md", file=sys.stderr)


if __name__ == "__main__":
    main()
