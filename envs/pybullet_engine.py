"""The pybullet engine (the reference): real bodies, LiDAR by `rayTestBatch`.

All N envs share one DIRECT client, each arena at its own spatial offset (collision-mask isolation
runs out past ~30 bodies in 32-bit masks; offsets do not). Robots are moved kinematically each
control step and sit in collision group 0, so the LiDAR's rays, cast from the robot centre,
never hit the robot's own body.
"""

from __future__ import annotations

import math
import tempfile

import numpy as np
import pybullet
import torch
from pybullet_utils.bullet_client import BulletClient

from envs.geometry import positions_at
from envs.nav_env import NavVecEnv
from envs.urdf import local, side_mesh, write_urdfs
from envs.world import World

# pybullet returns nothing for a batch of 16384 rays or more (MAX_RAY_INTERSECTION_BATCH_SIZE)
RAY_BATCH_LIMIT = 16383

BODY_SHAPES = {
    "circle": lambda c, s: c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=s.radius, height=s.height),
    "box": lambda c, s: c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[s.length / 2, s.width / 2,
                                                                               s.height / 2]),
}
"""A layout primitive's pybullet collision shape, by kind (the world's own come from envs/urdf.py's URDFs)."""


def _mesh_shape(c: BulletClient, s, segments: int) -> int:
    """A layout primitive as a static triangle mesh of its side faces (env.pybullet.collision = mesh)."""
    vertices, triangles = side_mesh([local(s)], segments)
    return c.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices.tolist(), indices=triangles.ravel().tolist())


class PybulletNavEnv(NavVecEnv):
    """N envs in one pybullet client; same task logic as the batched engine."""

    def __init__(self, world: World, num_envs: int, seed: int = 0, device: str = "cpu"):
        super().__init__(world, num_envs, seed, device)
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        spacing = float(world.cfg["pybullet"]["env_spacing"])
        cols = math.ceil(math.sqrt(num_envs))
        i = np.arange(num_envs)
        self.offsets = np.stack([(i % cols) * spacing, (i // cols) * spacing], 1).astype(np.float64)
        self.lidar_z = float(world.cfg["lidar"]["height"])
        with tempfile.TemporaryDirectory() as tmp:
            urdf = write_urdfs(world, tmp)
            load = self.client.loadURDF
            self.arenas = [
                [load(str(urdf[f]), [*o, 0], useFixedBase=True) for f in ("walls.urdf", "obstacles.urdf")]
                for o in self.offsets
            ]
            self.robots = [load(str(urdf["robot.urdf"]), [*o, 0], useFixedBase=True) for o in self.offsets]
            self.goals = [load(str(urdf["goal.urdf"]), [*o, 0], useFixedBase=True) for o in self.offsets]
            # moving obstacles: a body per env and obstacle, moved to its pose at the env's time every step
            self.movers = [[load(str(urdf[f"moving_{k}.urdf"]), [*o, 0], useFixedBase=True)
                            for k in range(len(world.moving))] for o in self.offsets]
        for body in self.robots:
            self.client.setCollisionFilterGroupMask(body, -1, 0, 0)
        self._placed_goals = np.full((num_envs, 2), np.nan)
        # env.layout: each env's random obstacles, rebuilt at its episode resets
        self.layout_bodies: list[list[int]] = [[] for _ in range(num_envs)]
        if self.layout is not None:
            self._relayout(torch.arange(num_envs))

    def _relayout(self, ids: torch.Tensor) -> None:
        c, mesh = self.client, self.world.pybullet_collision == "mesh"
        for i in ids.tolist():
            for body in self.layout_bodies[i]:
                c.removeBody(body)
            self.layout_bodies[i] = []
            ox, oy = self.offsets[i]
            for s in self.layout.shapes(i):
                # a mesh's vertices run from z = 0, a primitive is centred on its half height
                if mesh:
                    shape, z = _mesh_shape(c, s, self.world.mesh_segments), 0.0
                else:
                    shape, z = BODY_SHAPES[s.kind](c, s), s.height / 2
                orn = [0.0, 0.0, math.sin(s.yaw / 2), math.cos(s.yaw / 2)]
                self.layout_bodies[i].append(c.createMultiBody(0, shape, -1, [ox + s.x, oy + s.y, z], orn))

    def close(self) -> None:
        """Disconnect the pybullet client."""
        self.client.disconnect()

    def _place(self, ids: torch.Tensor | None) -> None:
        idx = range(self.num_envs) if ids is None else ids.tolist()
        pose, goal = self.pose.cpu().numpy(), self.goal.cpu().numpy()
        reset = self.client.resetBasePositionAndOrientation
        if self.world.moving:
            ids_t = None if ids is None else ids
            mx, my, myaw = (v.numpy() for v in positions_at(self.world.moving, self.motion_times(ids_t)))
        for j, i in enumerate(idx):
            x, y, yaw = pose[i]
            ox, oy = self.offsets[i]
            reset(self.robots[i], [ox + x, oy + y, 0.0], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
            for k, body in enumerate(self.movers[i]):
                a = float(myaw[j, k])
                reset(body, [ox + mx[j, k], oy + my[j, k], 0.0], [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)])
            # the goal marker only moves when the goal does
            if not np.array_equal(self._placed_goals[i], goal[i]):
                reset(self.goals[i], [ox + goal[i, 0], oy + goal[i, 1], 0.0], [0.0, 0.0, 0.0, 1.0])
                self._placed_goals[i] = goal[i]

    def _cast(self, ids: torch.Tensor | None) -> torch.Tensor:
        pose = self.pose if ids is None else self.pose[ids]
        idx = np.arange(self.num_envs) if ids is None else ids.cpu().numpy()
        origin = self.lidar_origins(pose).cpu().numpy().astype(np.float64) + self.offsets[idx]  # [K, 2]
        ang = self.beam_world_angles(pose).cpu().numpy().astype(np.float64)  # [K, B]
        k, b = ang.shape
        start = np.empty((k, b, 3))
        start[..., :2] = origin[:, None, :]
        start[..., 2] = self.lidar_z
        end = start.copy()
        end[..., 0] += self.range_max * np.cos(ang)
        end[..., 1] += self.range_max * np.sin(ang)
        start, end = start.reshape(-1, 3), end.reshape(-1, 3)
        hits = []
        for lo in range(0, len(start), RAY_BATCH_LIMIT):
            hits += self.client.rayTestBatch(start[lo : lo + RAY_BATCH_LIMIT], end[lo : lo + RAY_BATCH_LIMIT])
        if len(hits) != k * b:
            raise RuntimeError(f"pybullet returned {len(hits)} ray results for {k * b} rays.")
        # each hit: (body id, link, hit fraction, position, normal); body id -1 means no hit
        frac = np.array([h[2] if h[0] >= 0 else 1.0 for h in hits], dtype=np.float32).reshape(k, b)
        return torch.from_numpy(frac * self.range_max).to(self.device)
