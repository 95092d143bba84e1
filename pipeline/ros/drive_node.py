"""The rclpy shell of pipeline.drive: topics wired to its Controller, and the wall-clock watchdog."""

from __future__ import annotations

import time
from collections import Counter
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from omegaconf import DictConfig
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from envs.config import ConfigError
from pipeline.drive import Command, Controller
from pipeline.ros.graph import Stop, serve_node
from pipeline.ros.messages import TWIST_TYPES, read_odom, read_scan, seconds, twist_msg
from pipeline.ros.sync import Pairer

GOAL_ECHO = "drive/goal"
"""Where the node publishes the goal it drives to (transient local): RViz shows it, the ROS 2 engine waits for it."""
LOGGED = ("goal reached", "collision", "not finite")


class DriveNode(Node):
    """Scan + odometry -> Controller -> cmd_vel; zero when either input is stale."""

    def __init__(self, cfg: DictConfig, ctl: Controller, stop: Stop, recorder: Any = None, name: str = "lyapnav_drive"):
        d = cfg.drive
        super().__init__(name, parameter_overrides=[Parameter("use_sim_time", value=bool(d.use_sim_time))])
        self.ctl, self.stop, self.recorder = ctl, stop, recorder
        self.stamped, self.stale_s = bool(d.stamped), float(d.stale_s)
        self.pairer = Pairer(ctl.task.control_dt)
        self.counts: Counter[str] = Counter()
        self.last_reason = ""
        self.seen: dict[str, float] = {}  # topic -> wall time (monotonic) of its last message
        self.stale = False
        self.holding = False  # the watchdog's zero held back until the next paired state (`hold`)
        self.cmd = self.create_publisher(TWIST_TYPES[self.stamped], str(d.topics.cmd_vel), 10)
        self.echo = self.create_publisher(PoseStamped, GOAL_ECHO,
                                          QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # the goal's subscription first: a goal and a scan that wait together are taken in that order
        self.create_subscription(PoseStamped, str(d.topics.goal), self.on_goal, 10)
        self.create_subscription(LaserScan, str(d.topics.scan), self.on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, str(d.topics.odom), self.on_odom, 10)
        # wall time, whatever use_sim_time says: a robot whose simulator stopped must still be stopped
        self.create_timer(ctl.task.control_dt, self.watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if ctl.goal is not None:
            self._echo(*ctl.goal)

    # ---- inputs ------------------------------------------------------------------------------------------
    def on_goal(self, msg: PoseStamped) -> None:
        self._record("goal_pose", msg)
        self.ctl.goal = (float(msg.pose.position.x), float(msg.pose.position.y))
        self.get_logger().info(f"goal ({self.ctl.goal[0]:.3f}, {self.ctl.goal[1]:.3f}) in {msg.header.frame_id or 'odom'}")
        self._echo(*self.ctl.goal, msg.header.stamp)

    def on_scan(self, msg: LaserScan) -> None:
        self.seen["scan"] = time.monotonic()
        self._record("scan", msg)
        ranges, shape, stamp = read_scan(msg)
        self._step(self.pairer.scan(stamp, (ranges, shape)))

    def on_odom(self, msg: Odometry) -> None:
        self.seen["odom"] = time.monotonic()
        self._record("odom", msg)
        pose, stamp = read_odom(msg)
        self._step(self.pairer.odometry(stamp, pose))

    # ---- outputs -----------------------------------------------------------------------------------------
    def _step(self, pair) -> None:
        if pair is None or self.stop.stopped:
            return
        self.holding = False
        (ranges, shape), pose, _ = pair
        try:
            cmd = self.ctl.act(ranges, shape, pose)
        except ConfigError as err:  # a scan that cannot give the policy's beams: refused at its first message
            self.stop.fail(err)
            return
        self.publish(cmd)

    def watchdog(self) -> None:
        if self.holding:
            return
        now = time.monotonic()
        old = [t for t in ("scan", "odom") if now - self.seen.get(t, -1e18) > self.stale_s]
        if old and not self.stop.stopped:
            if not self.stale:
                self.get_logger().warning(f"{' and '.join(old)} older than drive.stale_s = {self.stale_s:g} s: zero")
            self.publish(Command(0.0, 0.0, "stale"))
        self.stale = bool(old)

    def hold(self) -> None:
        """No stale zero until the next scan paired with odometry: the ROS 2 engine's robot, which it paused itself
        and now resumes. A lockstep world steps on the first cmd_vel after its state, so a zero sent before the node
        took that state would be the episode's first command and delay every later one by a step. (The engine stops
        waiting for a robot that never resumes after evaluate.ros2_timeout_s.)"""
        self.holding = True

    def publish(self, cmd: Command) -> None:
        self.counts[cmd.reason] += 1
        if cmd.reason in LOGGED and cmd.reason != self.last_reason:
            self.get_logger().warning(f"{cmd.reason}: zero velocity")
        self.last_reason = cmd.reason
        msg = twist_msg(cmd.v, cmd.w, self.stamped, seconds(self.get_clock().now().to_msg()))
        self.cmd.publish(msg)
        self._record("cmd_vel", msg)

    def _echo(self, x: float, y: float, stamp=None) -> None:
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        if stamp is not None:
            msg.header.stamp = stamp
        msg.pose.position.x, msg.pose.position.y, msg.pose.orientation.w = x, y, 1.0
        self.echo.publish(msg)

    def _record(self, topic: str, msg: Any) -> None:
        if self.recorder is not None:
            self.recorder.write(topic, msg, self.get_clock().now().nanoseconds)

    def halt(self, ack_s: float = 1.0) -> None:
        """Zero, sent and acknowledged (up to ack_s) before the node goes: the robot's last command is a stop."""
        self.publish(Command(0.0, 0.0, "shutdown"))
        self.cmd.wait_for_all_acked(Duration(seconds=ack_s))


def drive(cfg: DictConfig, ctl: Controller) -> dict[str, Any]:
    """Run the node until drive.duration_s, SIGINT or SIGTERM; zero velocity last."""
    from pipeline.ros.bag import Recorder

    recorder = Recorder(cfg.drive.record, str(cfg.drive.storage), bool(cfg.drive.stamped)) \
        if cfg.drive.record else None
    try:
        node, stop = serve_node(lambda stop: DriveNode(cfg, ctl, stop, recorder), cfg.drive.duration_s,
                                last=lambda n: n.halt())
    finally:
        if recorder is not None:
            recorder.close()
    return {"commands": dict(node.counts), "signal": stop.signal,
            **({"record": str(cfg.drive.record)} if cfg.drive.record else {})}
