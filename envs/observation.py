"""The one observation and the one action of the task, as pure functions: NavVecEnv and the ROS 2 node
(pipeline/drive.py) both call these, so a policy sees on the robot exactly what it saw in training.

    obs = observe(clip_ranges(ranges, 0.12, 3.5), *goal_geometry(pose, goal), obstacle_info=False)   # [N, 26]
    v, w = velocity(actions, v_min=0.0, v_max=0.22, w_max=2.84)                                    # [N] each
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from envs.rewards import wrap_angle


def beam_angles(beams: int, layout: str, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Beam k's angle from the robot's heading (rad, counter-clockwise, k = 0 straight ahead). [beams]

    uniform: k * 2 pi / beams, evenly round the circle. gazebo: Gazebo Classic's ray sensor spreads `samples` rays
    from min_angle to max_angle inclusive, angle_k = min + k (max - min) / (samples - 1); ROBOTIS's
    turtlebot3_burger.gazebo.xacro (turtlebot3 noetic) scans 0 -> 6.28319 rad, so k * 2 pi / (beams - 1) and the
    last beam points where the first does (6.28319 is 2 pi to 3e-6 rad, below a float32's resolution there).
    """
    step = 2 * math.pi / (beams - 1 if layout == "gazebo" else beams)
    return torch.arange(beams, dtype=dtype) * step


def observation_size(cfg) -> int:
    """Length of an observation: the LiDAR beams, distance and heading to the goal, and (obstacle_info)
    distance and angle of the nearest obstacle."""
    return int(cfg["lidar"]["beams"]) + 2 + 2 * bool(cfg["observation"]["obstacle_info"])


def clip_ranges(ranges: torch.Tensor, range_min: float, range_max: float) -> torch.Tensor:
    """Readings below range_min clamp to range_min (so a very close obstacle still reads as collision), above
    range_max to range_max (no hit)."""
    return ranges.clamp(range_min, range_max)


def goal_geometry(pose: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """pose [N, 3] (x, y, yaw), goal [N, 2] -> distance and heading to the goal, each [N]."""
    # distance |g - p|; heading = wrap(atan2(gy - y, gx - x) - yaw)
    dx, dy = goal[:, 0] - pose[:, 0], goal[:, 1] - pose[:, 1]
    return torch.hypot(dx, dy), wrap_angle(torch.atan2(dy, dx) - pose[:, 2])


def observe(ranges: torch.Tensor, d: torch.Tensor, heading: torch.Tensor, obstacle_info: bool) -> torch.Tensor:
    """Clipped ranges [N, beams], distance and heading [N] -> the observation [N, observation_size]."""
    parts = [ranges, heading.unsqueeze(1), d.unsqueeze(1)]
    if obstacle_info:
        # ROBOTIS's extra state (noetic environment_stage_2.py): the minimum range and np.argmin(scan_range),
        # the index 0..beams-1 of its beam, as a number (torch's min returns the first of equal minima, as
        # np.argmin does)
        m, k = ranges.min(1)
        parts += [m.unsqueeze(1), k.to(ranges.dtype).unsqueeze(1)]
    return torch.cat(parts, 1)


def velocity(actions: torch.Tensor, v_min: float, v_max: float, w_max: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Actions [N, 2] (clipped to [-1, 1]) -> linear velocity v [N] (m/s) and turn rate omega [N] (rad/s)."""
    a = actions.clamp(-1.0, 1.0)
    # a0 in [-1, 1] -> v in [v_min, v_max];  a1 in [-1, 1] -> omega in [-w_max, w_max]
    v = v_min + (a[:, 0] + 1.0) * (0.5 * (v_max - v_min))
    w = a[:, 1] * w_max
    return v, w


def action_of(v: torch.Tensor, w: torch.Tensor, v_min: float, v_max: float, w_max: float) -> torch.Tensor:
    """The inverse of `velocity` on its range: (v, omega) [N] each -> actions [N, 2] in [-1, 1] (clipped: a command
    beyond the robot's limits reads as the limit). What a recorded or commanded Twist was, as an action."""
    a0 = (v - v_min) / (0.5 * (v_max - v_min)) - 1.0
    return torch.stack((a0, w / w_max), 1).clamp(-1.0, 1.0)


@dataclass(frozen=True)
class Task:
    """The numbers of one env config that the observation and the action need (env.lidar, env.robot, ...)."""

    beam_angles: torch.Tensor
    range_min: float
    range_max: float
    obstacle_info: bool
    v_min: float
    v_max: float
    w_max: float
    collision_range: float
    reach: float
    control_dt: float

    @classmethod
    def from_cfg(cls, cfg: Any) -> Task:
        lid, r = cfg["lidar"], cfg["robot"]
        return cls(beam_angles(int(lid["beams"]), str(lid["layout"])), float(lid["range_min"]),
                   float(lid["range_max"]), bool(cfg["observation"]["obstacle_info"]), float(r["v_min"]),
                   float(r["v_max"]), float(r["w_max"]), float(cfg["collision_range"]),
                   float(cfg["goal"]["reach_distance"]), float(cfg["control_dt"]))

    def observation(self, ranges: torch.Tensor, pose: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Raw ranges [N, beams], pose [N, 3], goal [N, 2] -> the observation [N, observation_size]."""
        d, heading = goal_geometry(pose, goal)
        return observe(clip_ranges(ranges, self.range_min, self.range_max), d, heading, self.obstacle_info)

    def velocity(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return velocity(actions, self.v_min, self.v_max, self.w_max)

    def action_of(self, v: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return action_of(v, w, self.v_min, self.v_max, self.w_max)
