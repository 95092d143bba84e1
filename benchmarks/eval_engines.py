"""What one evaluation costs on each engine, and whether the engines agree on its episodes.

    python benchmarks/eval_engines.py --run-dirs artifacts/runs/lidar_uniform/ppo-none/s0 [...] [--repeats 2]

For each trained run dir, the evaluate stage's own episodes (evaluate.episodes single-goal episodes per start mode
of evaluate.starts, the stage's episode seeds) are rolled out with pipeline.evaluate.rollout on pybullet with each
collision form (env.pybullet.collision: convex, mesh) and on the batched engine, interleaved in this process, one
torch thread. It prints the median wall time per (engine, start mode) summed over the run dirs, its ratio to
pybullet convex, and how many episodes end as on pybullet mesh (the same outcome: success, collision or timeout;
and that after the same number of steps): the cross-engine check behind evaluating on mesh, or on the batched
engine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package

from omegaconf import OmegaConf  # noqa: E402

from pipeline import params  # noqa: E402
from pipeline.evaluate import rollout, start_modes  # noqa: E402
from pipeline.policy_io import load_policy  # noqa: E402

ENGINES = [("pybullet", "convex"), ("pybullet", "mesh"), ("batched", None)]
OUTCOMES = ("success", "collision", "timeout", "steps")


def _name(engine: tuple[str, str | None]) -> str:
    return engine[0] if engine[1] is None else f"{engine[0]} {engine[1]}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dirs", nargs="+", required=True, help="finished train run dirs (policy.pt, config.yaml)")
    ap.add_argument("--repeats", type=int, default=2, help="timed rollouts per (run, engine, start mode)")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per start mode (default: evaluate.episodes)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    wall: dict[tuple[str, str], list[float]] = {}
    agree: dict[tuple[str, str], list[int]] = {}
    episodes = 0
    base = params.config([])  # evaluate's settings as the stage has them (the run's config holds no evaluate)
    for run_dir in map(Path, args.run_dirs):
        cfg = OmegaConf.create(yaml.safe_load((run_dir / "config.yaml").read_text()))
        policy = load_policy(run_dir / "policy.pt")
        for start, s in start_modes(base).items():
            seed, n = s["seed_offset"] + int(cfg.seed), int(args.episodes or base.evaluate.episodes)
            ends = {}
            for rep in range(args.repeats):
                for engine in ENGINES:
                    env_cfg = OmegaConf.merge(cfg.env, {"pybullet": {"collision": engine[1] or "mesh"}})
                    t0 = time.perf_counter()
                    r, _ = rollout(policy, env_cfg, n, seed, backend=engine[0], random_start=s["random_start"])
                    wall.setdefault((_name(engine), start), [0.0] * args.repeats)[rep] += time.perf_counter() - t0
                    ends[engine] = torch.stack([r[k] for k in OUTCOMES], 1)
            ref = ends[("pybullet", "mesh")]
            for engine in ENGINES:
                same = ends[engine] == ref
                counts = agree.setdefault((_name(engine), start), [0, 0])
                counts[0] += int(same[:, :3].all(1).sum())  # the same outcome
                counts[1] += int(same.all(1).sum())  # ... after the same number of steps
            episodes += n
    starts = list(dict.fromkeys(k[1] for k in wall))
    print(f"# evaluation per engine: {len(args.run_dirs)} run(s), {episodes // len(starts)} episodes per start mode, "
          f"median of {args.repeats} interleaved repeats\n")
    print("| engine | start | wall s | vs pybullet convex | same outcome as pybullet mesh | same outcome and steps |")
    print("|---|---|---|---|---|---|")
    for start in starts:
        base_s = statistics.median(wall[("pybullet convex", start)])
        for engine in ENGINES:
            w = statistics.median(wall[(_name(engine), start)])
            (outcome, steps), total = agree[(_name(engine), start)], episodes // len(starts)
            print(f"| {_name(engine)} | {start} | {w:.1f} | {base_s / w:.2f}x | {outcome} / {total} | {steps} / {total} |")


if __name__ == "__main__":
    main()
