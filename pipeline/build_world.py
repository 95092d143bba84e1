"""Stage build_world: the world's geometry (world.json), its URDFs, and a picture of it (world.png).

    python -m pipeline.build_world [env=turtlebot3_stage1] [reward=robotis]
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import hydra
import matplotlib.pyplot as plt
import torch
from omegaconf import DictConfig

import envs
from envs.config import CONF_DIR
from envs.render import render_world
from envs.urdf import write_urdfs
from pipeline.cli import hydra_main, run_stage


def run(cfg: DictConfig) -> dict[str, Any]:
    """Check the world, then write artifacts/world/ and reports/figures/world.png."""
    world = envs.World.from_cfg(cfg.env)  # raises ConfigError before anything is written
    out_dir, figure = Path(cfg.build_world.out_dir), Path(cfg.build_world.figure)
    pose = torch.tensor([list(cfg.build_world.pose)], dtype=torch.float32)
    goal = torch.tensor([list(cfg.build_world.goal)], dtype=torch.float32)
    env = envs.make(cfg.env, 1, backend="pybullet")
    ranges = env.reset_to(pose, goal)["policy"][0, : env.beams].numpy()
    env.close()
    image = render_world(world, pose[0].numpy(), goal[0].numpy(), ranges)

    # write into a temporary folder, then move into place: a failure leaves no half-written world
    with tempfile.TemporaryDirectory(dir=out_dir.parent if out_dir.parent.exists() else None) as tmp:
        staged = Path(tmp) / "world"
        write_urdfs(world, staged)
        world.to_json(staged / "world.json")
        fig, ax = plt.subplots(figsize=(9.6, 7.2), dpi=100)
        ax.imshow(image)
        ax.set_axis_off()
        ax.set_title(f"{world.name}: obstacles (white), goal (red), robot and its {env.beams} LiDAR rays (blue)")
        fig.tight_layout()
        fig.savefig(staged / "world.png")
        plt.close(fig)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        figure.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staged / "world.png"), figure)
        shutil.move(str(staged), out_dir)
    return {"world": str(out_dir / "world.json"), "figure": str(figure), "goals": len(world.goal_grid)}


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage(run, cfg)


if __name__ == "__main__":
    hydra_main(main)
