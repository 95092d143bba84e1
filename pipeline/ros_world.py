"""Any lyapnav world served as a ROS 2 robot: a light stand-in for Gazebo (README, "On a robot").

    python -m pipeline.ros_world env=turtlebot3_stage2 [ros_world.backend=pybullet] [ros_world.lockstep=false]

It publishes `scan` as the real LDS-01 does (sensor_msgs/LaserScan: 360 samples from angle 0 at 1 degree, 0.0 for
no return), `odom` (nav_msgs/Odometry: the pose, and the velocity applied over the last step) and `/clock`; it
subscribes `cmd_vel` (Twist, or TwistStamped with ros_world.stamped) and offers `reset_simulation`,
`pause_physics` and `unpause_physics` (std_srvs/Empty, as Gazebo Classic does). reset_simulation puts the robot at
its `spawn` parameter ([x, y, yaw]; default ros_world.spawn or env.robot.spawn) with the world's clocks at an
episode's start, so the ROS 2 evaluation engine (pipeline/ros/engine.py) starts each episode where the evaluate
stage does.

The robot moves by the env's own kinematics at the commanded velocities, and its scan is the env's own ray caster
(ros_world.backend), with the env's 24 beams replaced by the LDS-01's 360; the samples that stand for the policy's
beams are cast along those beams' own angles (`align_samples`), so a policy on this robot sees the env's observation
bit for bit. It models no contact: a robot driven into an obstacle passes through
it (a collision is the min-range rule, which pipeline.drive and the engine apply as the env does).

ros_world.lockstep=true (default) advances one control step per cmd_vel received, the first after each published
state, and time runs on /clock only; false advances one step per control_dt of wall time with the last cmd_vel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from omegaconf import DictConfig, ListConfig, OmegaConf

import envs
from envs.config import choose, is_real, require
from envs.observation import beam_angles
from envs.scan import ScanShape, beam_samples
from pipeline.cli import stage_main

# the LDS-01 (ROBOTIS-GIT/hls_lfcd_lds_driver 024d643b, src/hlds_laser_publisher.cpp): angle_min 0, increment
# 2 pi / 360, 360 samples, range_min 0.12, range_max 3.5, a zero reading as 0.0
LDS01_SAMPLES = 360
LDS01 = ScanShape(0.0, 2 * math.pi / LDS01_SAMPLES, LDS01_SAMPLES)
ALIGN_RAD = 1e-5
"""A scan sample within this of a policy beam's angle is cast along that beam's angle exactly: float rounding apart
(24 uniform beams' k 2 pi / 24 and samples 15 k of 2 pi / 360 differ by up to 5e-7 rad in float32), not an angle."""
FAR_GOAL = [1.0e4, 1.0e4]
"""The env's goal inside the world: out of reach, so its own episode never ends (the world is a robot, not a task)."""


def check(cfg: DictConfig) -> dict[str, Any]:
    """Every ros_world.* value checked, one sentence each: {spawn}."""
    w = cfg.ros_world
    choose(dict.fromkeys(envs.BACKENDS), "ros_world.backend", w.backend)
    for k in ("lockstep", "stamped"):
        require(isinstance(w[k], bool), f"ros_world.{k}", w[k], "must be true or false")
    require(is_real(w.republish_s) and w.republish_s > 0, "ros_world.republish_s", w.republish_s,
            "must be a number of seconds > 0")
    require(w.duration_s is None or (is_real(w.duration_s) and w.duration_s > 0), "ros_world.duration_s",
            w.duration_s, "must be a number of seconds > 0, or null (until SIGINT or SIGTERM)")
    spawn = w.spawn if w.spawn is not None else cfg.env.robot.spawn
    ok = isinstance(spawn, list | ListConfig) and len(spawn) == 3 and all(is_real(v) for v in spawn)
    require(ok, "ros_world.spawn", OmegaConf.to_container(spawn) if isinstance(spawn, ListConfig) else spawn,
            "must be [x, y, yaw] (m, m, rad), or null (env.robot.spawn)")
    require(not OmegaConf.select(cfg, "env.layout.randomize"), "env.layout.randomize", True,
            "ros_world serves one fixed world; random layouts change at every episode reset, which a robot's world "
            "does not")
    return {"spawn": [float(v) for v in spawn]}


def world_env(cfg: DictConfig, backend: str) -> envs.NavVecEnv:
    """One env of cfg.env as the world: the LDS-01's 360 beams, no episode end of its own (no goal in reach, no
    timeout, no collision: ranges clamp at range_min > 0, so a collision range of 0 never triggers)."""
    env_cfg = OmegaConf.merge(cfg.env, {"lidar": {"beams": LDS01_SAMPLES, "layout": "uniform"},
                                        "max_episode_steps": 2**62, "collision_range": 0.0,
                                        "goal": {"on_reach": "respawn"}})
    env = envs.make(env_cfg, 1, backend=backend, seed=int(cfg.seed))
    align_samples(env, beam_angles(int(cfg.env.lidar.beams), str(cfg.env.lidar.layout)))
    return env


def align_samples(env: envs.NavVecEnv, beams) -> None:
    """The world's scan samples that stand for the policy's beams (`beams`, env.lidar.layout's angles) cast along the
    beams' own float32 angles where the two agree to ALIGN_RAD: the scan the robot reads, picked back to the policy's
    beams (envs/scan.py), is then the env's own cast, bit for bit. Beams between samples (the gazebo layout's
    k 2 pi / 23) take their nearest sample, as from a real LDS-01."""
    index = beam_samples(LDS01, beams.double().numpy())
    near = (env.beam_angles[index] - beams).abs() < ALIGN_RAD
    env.beam_angles[index[near.numpy()]] = beams[near]


def lds01_ranges(env: envs.NavVecEnv) -> np.ndarray:
    """The world's scan as the LDS-01 publishes it: its ranges [360], float32, 0.0 where nothing is in range."""
    ranges = env.ranges[0].numpy().copy()
    ranges[ranges >= env.range_max] = 0.0
    return ranges


def run(cfg: DictConfig) -> dict[str, Any]:
    """Serve cfg.env until ros_world.duration_s, SIGINT or SIGTERM."""
    from pipeline.ros import require_ros

    require_ros("python -m pipeline.ros_world")
    checked = check(cfg)
    envs.World.from_cfg(cfg.env)  # the world's own checks, one sentence each
    from pipeline.ros.world_node import serve

    return serve(cfg, world_env(cfg, str(cfg.ros_world.backend)), checked["spawn"])


if __name__ == "__main__":
    stage_main(run)

