"""A picture of the world as the paper's Fig. 2 shows it, rendered by pybullet's getCameraImage.

White cylinders, the red goal square, the robot and its LiDAR rays in blue (each ray a thin
visual-only box from the LiDAR to its reading).
"""

from __future__ import annotations

import math
import tempfile

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from envs.urdf import write_urdfs
from envs.world import World

_BLUE = [0.1, 0.35, 1.0, 1.0]


def render_world(
    world: World, pose: np.ndarray, goal: np.ndarray, ranges: np.ndarray, width: int = 960, height: int = 720,
    t: float = 0.0,
) -> np.ndarray:
    """RGB image [height, width, 3] of the arena with the robot at pose (x, y, yaw), goal and rays; moving
    obstacles (light grey) where they are at simulated time t."""
    c = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        half = world.half + world.cfg["arena"]["wall_thickness"]
        floor = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[half + 0.4, half + 0.4, 0.005],
                                    rgbaColor=[0.82, 0.82, 0.8, 1])
        c.createMultiBody(0, -1, floor, [0, 0, -0.006])
        with tempfile.TemporaryDirectory() as tmp:
            urdf = write_urdfs(world, tmp)
            c.loadURDF(str(urdf["walls.urdf"]), useFixedBase=True)
            c.loadURDF(str(urdf["obstacles.urdf"]), useFixedBase=True)
            for k, shape in enumerate(world.moving):
                p = shape.at(t)
                c.loadURDF(str(urdf[f"moving_{k}.urdf"]), [p.x, p.y, 0], c.getQuaternionFromEuler([0, 0, p.yaw]),
                           useFixedBase=True)
            c.loadURDF(str(urdf["goal.urdf"]), [goal[0], goal[1], 0.001], useFixedBase=True)
            x, y, yaw = (float(v) for v in pose)
            c.loadURDF(str(urdf["robot.urdf"]), [x, y, 0], c.getQuaternionFromEuler([0, 0, yaw]), useFixedBase=True)
        lid = world.cfg["lidar"]
        ox, oy = x + lid["mount_offset"] * math.cos(yaw), y + lid["mount_offset"] * math.sin(yaw)
        for k, r in enumerate(ranges):
            a = yaw + 2 * math.pi * k / len(ranges)
            shape = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[r / 2, 0.006, 0.003], rgbaColor=_BLUE)
            mid = [ox + r / 2 * math.cos(a), oy + r / 2 * math.sin(a), lid["height"]]
            c.createMultiBody(0, -1, shape, mid, c.getQuaternionFromEuler([0, 0, a]))
        # the camera backs off with the arena's size (5.6 m frames ROBOTIS's 3.7 m square)
        distance = 5.6 * (world.half + world.cfg["arena"]["wall_thickness"]) / 2.0
        view = c.computeViewMatrixFromYawPitchRoll([0, 0, 0], distance, yaw=0, pitch=-62, roll=0, upAxisIndex=2)
        proj = c.computeProjectionMatrixFOV(fov=50, aspect=width / height, nearVal=0.1, farVal=20)
        img = c.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER,
                               lightDirection=[1, 1, 3], shadow=0)
        return np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)[..., :3]
    finally:
        c.disconnect()
