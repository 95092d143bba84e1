"""The rclpy shell of pipeline.ros_world: the env stepped by cmd_vel, published as an LDS-01 scan, odometry and
/clock, with Gazebo Classic's reset, pause and unpause services."""

from __future__ import annotations

import math
import time
from typing import Any

import torch
from nav_msgs.msg import Odometry
from omegaconf import DictConfig
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty

import envs
from pipeline.ros.graph import Stop, serve_node
from pipeline.ros.messages import TWIST_TYPES, clock_msg, odom_msg, read_twist, scan_msg
from pipeline.ros_world import FAR_GOAL, LDS01, lds01_ranges


class WorldNode(Node):
    """One robot in one lyapnav world."""

    def __init__(self, cfg: DictConfig, env: envs.NavVecEnv, spawn: list[float], stop: Stop):
        super().__init__("lyapnav_world")
        w = cfg.ros_world
        self.env, self.stop = env, stop
        self.lockstep, self.republish_s = bool(w.lockstep), float(w.republish_s)
        self.frames = {k: str(v) for k, v in w.frames.items()}
        self.dt = env.dt
        self.declare_parameter("spawn", [float(v) for v in spawn])
        self.t, self.steps = 0.0, 0
        self.paused, self.awaiting, self.published_at = False, False, 0.0
        self.applied, self.command = (0.0, 0.0), (0.0, 0.0)
        qos = QoSProfile(depth=10)
        self.scan_pub = self.create_publisher(LaserScan, str(w.topics.scan), qos)
        self.odom_pub = self.create_publisher(Odometry, str(w.topics.odom), qos)
        self.clock_pub = self.create_publisher(Clock, str(w.topics.clock), qos)
        self.create_subscription(TWIST_TYPES[bool(w.stamped)], str(w.topics.cmd_vel), self.on_cmd, qos)
        self.create_service(Empty, "reset_simulation", self.on_reset)
        self.create_service(Empty, "pause_physics", self.on_pause)
        self.create_service(Empty, "unpause_physics", self.on_unpause)
        self.create_timer(self.republish_s if self.lockstep else self.dt, self.on_timer)
        self._place()
        self.publish_state()

    # ---- the robot ---------------------------------------------------------------------------------------
    def _place(self) -> None:
        """The robot at its spawn parameter, the world's clocks at an episode's start."""
        spawn = [float(v) for v in self.get_parameter("spawn").value]
        with torch.inference_mode():
            self.env.reset_to(torch.tensor([spawn]), torch.tensor([FAR_GOAL]), steps=torch.zeros(1, dtype=torch.long),
                              world_steps=torch.zeros(1, dtype=torch.long))
        self.applied = (0.0, 0.0)

    def advance(self, v: float, w: float) -> None:
        """One control step at the command (v, omega), clipped to the env's robot ([v_min, v_max], |omega| <= w_max,
        the range of the env's action map). The velocities themselves drive the env, in its float32: a lyapnav
        policy's command (float32 on the wire as float64) moves the robot exactly as the env's own step would."""
        e = self.env
        vv = torch.tensor([v], dtype=torch.float32).clamp(e.v_min, e.v_max)
        ww = torch.tensor([w], dtype=torch.float32).clamp(-e.w_max, e.w_max)
        with torch.inference_mode():
            e.move(vv, ww)
        self.applied = (float(vv[0]), float(ww[0]))
        self.t += self.dt
        self.steps += 1
        self.publish_state()

    def publish_state(self) -> None:
        ranges = lds01_ranges(self.env)
        pose = tuple(float(x) for x in self.env.pose[0])
        f = self.frames
        self.odom_pub.publish(odom_msg(pose, *self.applied, self.t, f["odom"], f["base"]))
        self.scan_pub.publish(scan_msg(ranges, LDS01, self.t, f["scan"], self.env.range_min, self.env.range_max,
                                       self.dt))
        self.clock_pub.publish(clock_msg(self.t))
        self.awaiting, self.published_at = True, time.monotonic()

    # ---- callbacks ---------------------------------------------------------------------------------------
    def on_cmd(self, msg: Any) -> None:
        v, w = read_twist(msg)
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0  # a robot's firmware would not take NaN either
        if not self.lockstep:
            self.command = (v, w)
        elif self.awaiting and not self.paused:
            self.awaiting = False  # the first cmd_vel after a state steps the world; later ones wait for the next
            self.advance(v, w)

    def on_timer(self) -> None:
        if self.paused:
            return
        if not self.lockstep:
            self.advance(*self.command)
        elif self.awaiting and time.monotonic() - self.published_at >= self.republish_s:
            self.publish_state()  # a driver that started after the state was sent gets it again

    def on_reset(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        self._place()
        self.t += self.dt  # the reset state gets a stamp of its own, after every state before it
        if not self.paused:
            self.publish_state()
        return response

    def on_pause(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        self.paused, self.awaiting = True, False
        return response

    def on_unpause(self, request: Empty.Request, response: Empty.Response) -> Empty.Response:
        self.paused = False
        self.publish_state()
        return response


def serve(cfg: DictConfig, env: envs.NavVecEnv, spawn: list[float]) -> dict[str, Any]:
    """Serve the world until ros_world.duration_s, SIGINT or SIGTERM."""
    torch.set_num_threads(1)  # one robot: 360 rays, nothing to share among threads
    try:
        node, stop = serve_node(lambda stop: WorldNode(cfg, env, spawn, stop), cfg.ros_world.duration_s)
    finally:
        env.close()
    return {"steps": node.steps, "sim_time_s": round(node.t, 6), "signal": stop.signal}


__all__ = ["WorldNode", "serve"]
