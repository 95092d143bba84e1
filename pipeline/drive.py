"""The trained policy as a ROS 2 node: scan and odometry in, cmd_vel out (README, "On a robot").

    python -m pipeline.drive drive.run_dir=artifacts/runs/paper/ppo-lyapunov/s0 drive.goal=[1.0,-0.5]
    python -m pipeline.drive drive.model_uri=models:/lyapnav-ppo-lyapunov/latest drive.use_sim_time=true
    python -m pipeline.drive drive.run_dir=<run> replay=<bag>     # offline: where the policy now differs (drive.replay)

It subscribes `scan` (sensor_msgs/LaserScan, sensor-data QoS), `odom` (nav_msgs/Odometry) and `goal_pose`
(geometry_msgs/PoseStamped), and publishes `cmd_vel` (Twist, or TwistStamped with drive.stamped) once per control
step: at each scan paired with its odometry (pipeline/ros/sync.py), the LDS-01's and Gazebo's 5 Hz being the env's
control_dt. The policy is policy.onnx (a train run's, or the registered model's) run by onnxruntime; nothing
pickled is loaded. The observation and the action are envs/observation.py's and envs/scan.py's, as in training.

Safety: zero velocity while the scan or odometry is older than drive.stale_s of wall time (checked every
control_dt), with no goal, at the goal (distance < reach_distance; then it waits for the next goal), below the
collision range (with a log line), for an action that is not finite, and on SIGINT and SIGTERM before it exits.
The command is clipped to drive.limits, the Burger's (conf/drive/burger.yaml cites them).

This module imports rclpy only in `run`: without the `ros` extra it says so in one sentence and exits 2.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, ListConfig

from envs.config import choose, is_real, require
from envs.observation import Task, goal_geometry, observation_size
from envs.scan import INVALID_RETURN, ScanShape, beam_samples, convert_ranges
from pipeline.cli import stage_main

log = logging.getLogger("lyapnav.drive")

STORAGES = ("mcap", "sqlite3")
ALIASES = {"replay": "drive.replay"}
"""The command line's short keys (pipeline.cli.expand_aliases): ``python -m pipeline.drive replay=<bag>``."""


@dataclass
class Command:
    """One control step's output: the velocity sent and why."""

    v: float
    w: float
    reason: str
    """policy | no goal | goal reached | collision | not finite | stale | shutdown"""
    action: np.ndarray | None = None
    """The policy's action [2] (before clipping), where it ran."""


class Controller:
    """The node's whole computation, without ROS: (ranges, scan shape, pose) -> Command, with the goal and safety
    rules. The node and replay (pipeline/ros/bag.py) call this; a test drives it directly."""

    def __init__(self, task: Task, policy: Any, limits: tuple[float, float], invalid_return: str, topic: str = "scan"):
        self.task, self.policy, self.topic = task, policy, topic
        self.v_limit, self.w_limit = limits
        self.invalid_return = invalid_return
        self.beam_angles = task.beam_angles.double().numpy()
        self.goal: tuple[float, float] | None = None
        self._shape: ScanShape | None = None
        self._index: np.ndarray | None = None

    def beams(self, ranges: np.ndarray, shape: ScanShape) -> np.ndarray:
        """The scan's beams of env.lidar.layout (raw, clipped); a scan that cannot give them is refused at once."""
        if shape != self._shape:  # the first message, or a scanner that changed its layout
            self._index, self._shape = beam_samples(shape, self.beam_angles, self.topic), shape
        return convert_ranges(ranges, self._index, self.task.range_min, self.task.range_max, self.invalid_return)

    def act(self, ranges: np.ndarray, shape: ScanShape, pose: tuple[float, float, float]) -> Command:
        beams = self.beams(ranges, shape)
        if self.goal is None:
            return Command(0.0, 0.0, "no goal")
        t = torch.from_numpy(beams)[None]
        p = torch.tensor([pose], dtype=torch.float32)
        g = torch.tensor([self.goal], dtype=torch.float32)
        obs = self.task.observation(t, p, g)
        if float(goal_geometry(p, g)[0][0]) < self.task.reach:
            self.goal = None  # reached: wait for the next goal
            return Command(0.0, 0.0, "goal reached")
        if float(beams.min()) < self.task.collision_range:
            return Command(0.0, 0.0, "collision")
        action = np.asarray(self.policy(obs), dtype=np.float32).reshape(-1)[:2]
        if not np.isfinite(action).all():
            return Command(0.0, 0.0, "not finite", action)
        v, w = self.task.velocity(torch.from_numpy(action)[None])
        return Command(float(np.clip(float(v[0]), -self.v_limit, self.v_limit)),
                       float(np.clip(float(w[0]), -self.w_limit, self.w_limit)), "policy", action)


class NumpyPolicy:
    """An onnxruntime session as obs tensor [1, n] -> actions array [1, 2]."""

    def __init__(self, session: Any):
        self.session, self.input = session, session.get_inputs()[0].name

    def __call__(self, obs: torch.Tensor) -> np.ndarray:
        return self.session.run(None, {self.input: obs.numpy().astype(np.float32, copy=False)})[0]


def load_onnx(cfg: DictConfig, key_prefix: str = "drive") -> NumpyPolicy:
    """drive.model_uri's registered ONNX model, or drive.run_dir's (default train.run_dir's) policy.onnx."""
    d = cfg.drive
    num_obs = observation_size(cfg.env)
    if d.model_uri:
        from pipeline.models import load_policy_model  # which checks tracking.uri's store first

        return NumpyPolicy(load_policy_model(cfg.tracking.uri, d.model_uri, num_obs, f"{key_prefix}.model_uri").session)
    import onnxruntime

    run_dir = Path(d.run_dir or cfg.train.run_dir)
    path = run_dir / "policy.onnx"
    require(path.is_file(), f"{key_prefix}.run_dir", str(run_dir),
            "it holds no policy.onnx; train it first with python -m pipeline.train, or name a finished train run dir "
            "or a drive.model_uri")
    try:
        session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as err:  # a torn or foreign file
        first = " ".join(str(err).split())[:200].rstrip(".")
        require(False, f"{key_prefix}.run_dir", str(run_dir), f"its policy.onnx does not load ({first})")
    shape = session.get_inputs()[0].shape
    require(len(shape) == 2 and shape[1] == num_obs, f"{key_prefix}.run_dir", str(run_dir),
            f"its policy.onnx takes {shape}, not [batch, {num_obs}] as this env's observations")
    return NumpyPolicy(session)


def _goal(value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    ok = isinstance(value, list | tuple | ListConfig) and len(value) == 2 and all(is_real(v) for v in value)
    require(ok, "drive.goal", list(value) if isinstance(value, ListConfig) else value,
            "must be [x, y] in metres in the odom frame, or null (wait for goal_pose)")
    return float(value[0]), float(value[1])


def check_drive(cfg: DictConfig) -> dict[str, Any]:
    """Every drive.* value checked, in one sentence each: {goal, limits, stale_s, ...}."""
    d = cfg.drive
    require(isinstance(d.stamped, bool), "drive.stamped", d.stamped, "must be true (TwistStamped) or false (Twist)")
    require(isinstance(d.use_sim_time, bool), "drive.use_sim_time", d.use_sim_time, "must be true or false")
    require(is_real(d.stale_s) and d.stale_s > 0, "drive.stale_s", d.stale_s, "must be a number of seconds > 0")
    require(d.duration_s is None or (is_real(d.duration_s) and d.duration_s > 0), "drive.duration_s", d.duration_s,
            "must be a number of seconds > 0, or null (until SIGINT or SIGTERM)")
    require(is_real(d.replay_atol) and d.replay_atol >= 0, "drive.replay_atol", d.replay_atol, "must be a number >= 0")
    choose(dict.fromkeys(STORAGES), "drive.storage", d.storage)
    choose(INVALID_RETURN, "drive.scan.invalid_return", d.scan.invalid_return)
    for k in ("v_max", "w_max"):
        require(is_real(d.limits[k]) and d.limits[k] > 0, f"drive.limits.{k}", d.limits[k], "must be a number > 0")
    for k in ("scan", "odom", "goal", "cmd_vel"):
        require(isinstance(d.topics[k], str) and d.topics[k] != "", f"drive.topics.{k}", d.topics[k],
                "must be a topic name")
    if d.record is not None:
        require(isinstance(d.record, str) and not Path(d.record).exists(), "drive.record", d.record,
                "must name a folder that does not exist yet (the bag is created there)")
        require(Path(d.record).absolute().parent.is_dir(), "drive.record", d.record, "its parent folder must exist")
    if d.replay is not None:
        require(isinstance(d.replay, str) and Path(d.replay).is_dir(), "drive.replay", d.replay,
                "must name a rosbag2 folder (written by drive.record); replay=<bag> sets it")
    return {"goal": _goal(d.goal), "limits": (float(d.limits.v_max), float(d.limits.w_max)),
            "stale_s": float(d.stale_s)}


def controller(cfg: DictConfig) -> Controller:
    """The checked config's Controller, its policy loaded."""
    checked = check_drive(cfg)
    ctl = Controller(Task.from_cfg(cfg.env), load_onnx(cfg), checked["limits"], str(cfg.drive.scan.invalid_return),
                     str(cfg.drive.topics.scan))
    ctl.goal = checked["goal"]
    return ctl


def run(cfg: DictConfig) -> dict[str, Any]:
    """Drive until drive.duration_s, SIGINT or SIGTERM (zero velocity last), or replay drive.replay."""
    from pipeline.ros import require_ros

    require_ros("python -m pipeline.drive")
    ctl = controller(cfg)
    if cfg.drive.replay is not None:
        from pipeline.ros.bag import replay

        return replay(cfg, ctl)
    from pipeline.ros.drive_node import drive

    return drive(cfg, ctl)


if __name__ == "__main__":
    stage_main(run, ALIASES)
