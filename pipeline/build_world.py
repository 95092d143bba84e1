"""Stage build_world: the world's geometry (world.json), its URDFs, and a picture of it (world.png).

    python -m pipeline.build_world [env=turtlebot3_stage4] [build_world.figure=reports/figures/turtlebot3_stage4.png]

The picture has two panels: pybullet's render (the paper's Fig. 2: robot, goal, LiDAR rays) and a top-down map
drawn from the same primitives (walls, obstacles, moving obstacles at t = 0 with their paths, goal candidates).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import torch
from omegaconf import DictConfig

import envs
from envs.geometry import draw as draw_shapes
from envs.render import render_world
from envs.urdf import write_urdfs
from pipeline.cli import stage_main
from pipeline.lock import one_writer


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

    # write into a temporary folder, then move into place: a failure leaves no half-written world; one writer at a
    # time (its folder's lock), or a second build_world would remove the first's world between its rmtree and move
    with one_writer(out_dir.parent, "build_world.out_dir", note_pid=False), \
            tempfile.TemporaryDirectory(dir=out_dir.parent) as tmp:
        staged = Path(tmp) / "world"
        write_urdfs(world, staged)
        world.to_json(staged / "world.json")
        fig, (ax, top) = plt.subplots(1, 2, figsize=(15.6, 7.2), dpi=100, gridspec_kw={"width_ratios": [4, 3]})
        ax.imshow(image)
        ax.set_axis_off()
        ax.set_title(f"{world.name}: obstacles (white), goal (red), robot and its {env.beams} LiDAR rays (blue)")
        draw_map(top, world)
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


def draw_map(ax, world: envs.World) -> None:
    """Top-down map: walls, static obstacles (white), moving ones at t = 0 (grey) with their paths, goal candidates."""
    h, t = world.half, world.cfg["arena"]["wall_thickness"]
    ax.add_patch(plt.Rectangle((-h - t, -h - t), 2 * (h + t), 2 * (h + t), color="0.55"))
    ax.add_patch(plt.Rectangle((-h, -h), 2 * h, 2 * h, color="0.93"))
    draw_shapes(ax, world.shapes)
    goals = torch.tensor(world.goal_grid)
    ax.plot(goals[:, 0], goals[:, 1], ".", ms=2.5, color="tab:red", label=f"goal candidates ({len(goals)})")
    sx, sy = world.cfg["robot"]["spawn"][:2]
    ax.plot(sx, sy, "^", color="black", ms=8, label="spawn")
    ax.set_aspect("equal")
    ax.set_xlim(-h - t - 0.05, h + t + 0.05)
    ax.set_ylim(-h - t - 0.05, h + t + 0.05)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    moving = f", {len(world.moving)} moving (grey, paths dashed)" if world.moving else ""
    ax.set_title(f"map: {len(world.static)} static obstacles{moving}")


if __name__ == "__main__":
    stage_main(run)
