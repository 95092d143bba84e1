"""The world description both engines build from: arena walls, obstacle primitives, goal grid, robot and LiDAR.

The obstacles are `envs.geometry.Shape`s: env.obstacles.positions (cylinders of env.obstacles.radius, ROBOTIS
stage 2's form) and env.obstacles.shapes (any primitives, static or moving), in one tuple `World.shapes`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from envs.config import is_int, is_real, require, to_dict
from envs.geometry import Shape, check_shapes, free, shape_from_cfg


@dataclass(frozen=True)
class Box:
    """An axis-aligned wall: centre (x, y), half extents (hx, hy), height h."""

    x: float
    y: float
    hx: float
    hy: float
    h: float


# env.lidar.layout: the beams' angles (envs.observation.beam_angles)
LIDAR_LAYOUTS = ("uniform", "gazebo")
# what ends an episode's goal: on_reach (respawn a new one and go on | end the episode), on_failure (after a
# collision or a timeout: keep the goal | draw a new one)
GOAL_RULES = {"on_reach": ("respawn", "end"), "on_failure": ("keep", "new")}

# env.pybullet's collision forms (envs/urdf.py) and the values of a config that names none
PYBULLET_COLLISIONS = ("convex", "mesh")
PYBULLET_DEFAULTS = {"collision": "mesh", "mesh_segments": 256}


def _pybullet(cfg: dict[str, Any]) -> dict[str, Any]:
    """env.pybullet over PYBULLET_DEFAULTS."""
    return {**PYBULLET_DEFAULTS, **(cfg.get("pybullet") or {})}


@dataclass(frozen=True)
class Cylinder:
    """A static obstacle: centre (x, y), radius r, height h."""

    x: float
    y: float
    r: float
    h: float


@dataclass(frozen=True)
class World:
    """Geometry and limits read from an env config; checked once, here, for both engines."""

    name: str
    half: float  # half of the arena interior side
    walls: tuple[Box, ...]
    shapes: tuple[Shape, ...]  # every obstacle primitive, static and moving
    goal_grid: tuple[tuple[float, float], ...]  # goals allowed by the static rules (obstacles, origin)
    cfg: dict[str, Any]  # the full env config as a plain dict

    @property
    def pybullet_collision(self) -> str:
        """How pybullet's obstacles collide (env.pybullet.collision): "convex" URDF solids or "mesh"."""
        return _pybullet(self.cfg)["collision"]

    @property
    def mesh_segments(self) -> int:
        """Sides of a circle's mesh when pybullet_collision is "mesh" (env.pybullet.mesh_segments)."""
        return int(_pybullet(self.cfg)["mesh_segments"])

    @property
    def static(self) -> tuple[Shape, ...]:
        return tuple(s for s in self.shapes if not s.moving)

    @property
    def moving(self) -> tuple[Shape, ...]:
        return tuple(s for s in self.shapes if s.moving)

    @property
    def cylinders(self) -> tuple[Cylinder, ...]:
        """The static circles (ROBOTIS stage 2's cylinders)."""
        return tuple(Cylinder(s.x, s.y, s.radius, s.height) for s in self.static if s.kind == "circle")

    @classmethod
    def from_cfg(cls, cfg: DictConfig | dict[str, Any]) -> World:  # noqa: C901 (one check per key, in order)
        """Build and check the world; raises ConfigError naming the first bad key."""
        c = to_dict(cfg)
        a, o, g, r, lid = c["arena"], c["obstacles"], c["goal"], c["robot"], c["lidar"]
        require(a["interior"] > 0, "env.arena.interior", a["interior"], "must be > 0 m")
        require(a["wall_thickness"] > 0, "env.arena.wall_thickness", a["wall_thickness"], "must be > 0 m")
        require(
            is_int(lid["beams"]) and lid["beams"] > 0, "env.lidar.beams", lid["beams"],
            "must be an integer > 0",
        )
        require(lid["range_min"] >= 0, "env.lidar.range_min", lid["range_min"], "must be >= 0 m")
        require(
            lid["range_min"] < lid["range_max"], "env.lidar.range_min", lid["range_min"],
            f"must be below env.lidar.range_max = {lid['range_max']}",
        )
        require(lid["noise_std"] >= 0, "env.lidar.noise_std", lid["noise_std"], "must be >= 0 m")
        require(lid.get("layout") in LIDAR_LAYOUTS, "env.lidar.layout", lid.get("layout"),
                "must be one of " + ", ".join(LIDAR_LAYOUTS))
        require(lid["layout"] != "gazebo" or lid["beams"] >= 2, "env.lidar.beams", lid["beams"],
                "must be >= 2 with env.lidar.layout=gazebo (its first and last beam share an angle)")
        for key, allowed in GOAL_RULES.items():
            require(g.get(key) in allowed, f"env.goal.{key}", g.get(key), "must be one of " + ", ".join(allowed))
        require(is_real(r["v_max"]) and r["v_max"] > 0, "env.robot.v_max", r["v_max"], "must be a number > 0 m/s")
        require(is_real(r["v_min"]) and r["v_min"] < r["v_max"], "env.robot.v_min", r["v_min"],
                f"must be a number below v_max = {r['v_max']}")
        require(r["w_max"] > 0, "env.robot.w_max", r["w_max"], "must be > 0 rad/s")
        require(c["control_dt"] > 0, "env.control_dt", c["control_dt"], "must be > 0 s")
        require(
            is_int(c["max_episode_steps"]) and c["max_episode_steps"] > 0, "env.max_episode_steps",
            c["max_episode_steps"], "must be an integer > 0",
        )
        require(g["grid"]["step"] > 0, "env.goal.grid.step", g["grid"]["step"], "must be > 0 m")
        # checked here, before any engine or stage writes a file; envs/urdf.py builds both forms
        pb = _pybullet(c)
        require(pb["collision"] in PYBULLET_COLLISIONS, "env.pybullet.collision", pb["collision"],
                "must be one of " + ", ".join(PYBULLET_COLLISIONS))
        require(is_int(pb["mesh_segments"]) and pb["mesh_segments"] >= 8, "env.pybullet.mesh_segments",
                pb["mesh_segments"], "must be an integer >= 8 (sides of a circle's mesh)")
        require(is_real(o["radius"]) and o["radius"] > 0, "env.obstacles.radius", o["radius"], "must be a number > 0 m")
        require(is_real(o["height"]) and o["height"] > 0, "env.obstacles.height", o["height"], "must be a number > 0 m")
        half = a["interior"] / 2
        for i, (x, y) in enumerate(o["positions"]):
            require(
                max(abs(x), abs(y)) + o["radius"] <= half, f"env.obstacles.positions[{i}]", [x, y],
                f"the cylinder (radius {o['radius']}) must lie inside the arena |x|, |y| <= {half}",
            )
        shapes = [Shape("circle", float(x), float(y), radius=float(o["radius"]), height=float(o["height"]))
                  for x, y in o["positions"]]
        keys = [f"env.obstacles.positions[{i}]" for i in range(len(shapes))]
        listed = o.get("shapes") or []
        require(isinstance(listed, list), "env.obstacles.shapes", listed, "must be a list of primitives")
        for i, d in enumerate(listed):
            shapes.append(shape_from_cfg(d, f"env.obstacles.shapes[{i}]", float(o["height"])))
            keys.append(f"env.obstacles.shapes[{i}]")
        check_shapes(tuple(shapes), keys, half, half + a["wall_thickness"])
        for key, (x, y) in (("env.goal.first", g["first"]), ("env.robot.spawn", r["spawn"][:2])):
            require(max(abs(x), abs(y)) < half, key, [x, y], f"must lie inside the arena |x|, |y| < {half}")
        if not r.get("randomize_spawn"):  # a fixed spawn inside an obstacle collides at every episode's first step
            margin = float(c["collision_range"]) + abs(float(lid["mount_offset"]))  # every beam starts within the mount
            spawn = torch.tensor([[float(r["spawn"][0]), float(r["spawn"][1])]], dtype=torch.float64)
            require(bool(free(tuple(shapes), half, spawn, margin)[0]), "env.robot.spawn", list(r["spawn"]),
                    f"must lie at least {margin:g} m (env.collision_range + |env.lidar.mount_offset|) from every "
                    "obstacle surface and wall at t = 0, or every episode from it collides at its first step")

        # Walls: four boxes whose inner faces bound the interior; long enough to close the corners.
        t, h = a["wall_thickness"], a["wall_height"]
        c_off, long_half = half + t / 2, half + t
        walls = (
            Box(c_off, 0.0, t / 2, long_half, h), Box(-c_off, 0.0, t / 2, long_half, h),
            Box(0.0, c_off, long_half, t / 2, h), Box(0.0, -c_off, long_half, t / 2, h),
        )
        centres = g.get("exclude_centres")
        if centres is None:  # ROBOTIS respawnGoal rejects goals near the obstacles' centres (at t = 0)
            centres = [[s.x, s.y] for s in shapes]
        if g.get("points") is not None:  # a fixed list (ROBOTIS stage 4) instead of the grid
            grid = tuple((float(x), float(y)) for x, y in g["points"])
            for i, p in enumerate(grid):
                require(max(abs(p[0]), abs(p[1])) < half, f"env.goal.points[{i}]", list(p),
                        f"must lie inside the arena |x|, |y| < {half}")
        else:
            grid = _static_goal_grid(g, centres)
        require(len(grid) > 0, "env.goal.grid", g["grid"], "leaves no goal clear of the obstacles and origin")
        return cls(c["name"], half, walls, tuple(shapes), grid, c)

    def to_json(self, path: str | Path) -> None:
        """Write the geometry (and the config it came from) as JSON."""
        doc = {
            "name": self.name,
            "half": self.half,
            "walls": [asdict(w) for w in self.walls],
            "cylinders": [asdict(cy) for cy in self.cylinders],
            "shapes": [{**asdict(s), "motion": None if s.motion is None else {"type": type(s.motion).__name__.lower(),
                                                                            **asdict(s.motion)}}
                       for s in self.shapes],
            "goal_grid": [list(p) for p in self.goal_grid],
            "cfg": self.cfg,
        }
        Path(path).write_text(json.dumps(doc, indent=2) + "\n")


def _static_goal_grid(g: dict[str, Any], obstacles: list[list[float]]) -> tuple[tuple[float, float], ...]:
    """ROBOTIS respawnGoal's candidates: x, y on the grid, not within clearance (per axis) of obstacles/origin.

    Grid values are counted in whole steps so 0.1-spaced values compare exactly.
    """
    step, low, high = g["grid"]["step"], g["grid"]["low"], g["grid"]["high"]
    n = int(math.floor((high - low) / step + 1e-9)) + 1
    values = [round(low + k * step, 10) for k in range(n)]
    eps = 1e-9  # ROBOTIS rejects |dx| <= 0.4 and |dy| <= 0.4: keep the boundary rejected under float error
    # a null clearance rejects nothing (ROBOTIS's ROS 2 stages draw goals from the whole grid)
    centres = [(c, g["obstacle_clearance"]) for c in obstacles if g["obstacle_clearance"] is not None]
    centres += [((0.0, 0.0), g["origin_clearance"])] if g["origin_clearance"] is not None else []
    return tuple(
        (x, y)
        for x in values
        for y in values
        if not any(abs(x - cx) <= cl + eps and abs(y - cy) <= cl + eps for (cx, cy), cl in centres)
    )
