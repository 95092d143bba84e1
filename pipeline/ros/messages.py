"""ROS 2 messages <-> numbers, with nothing else in them: what the node, the world, the engine and replay share."""

from __future__ import annotations


import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan

from envs.scan import ScanShape, quaternion_of, yaw_of


def stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (nanoseconds rounded, so a stamp read back is the same step's)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def scan_msg(ranges: np.ndarray, shape: ScanShape, t: float, frame: str, range_min: float, range_max: float,
             scan_time: float) -> LaserScan:
    msg = LaserScan()
    msg.header.stamp, msg.header.frame_id = stamp(t), frame
    msg.angle_min, msg.angle_increment = float(shape.angle_min), float(shape.angle_increment)
    msg.angle_max = float(shape.angle_min + (shape.count - 1) * shape.angle_increment)
    msg.scan_time, msg.range_min, msg.range_max = float(scan_time), float(range_min), float(range_max)
    msg.ranges = np.asarray(ranges, dtype=np.float32).tolist()
    return msg


def read_scan(msg: LaserScan) -> tuple[np.ndarray, ScanShape, float]:
    """(ranges [count], what the scan covers, stamp in seconds)."""
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    return ranges, ScanShape(float(msg.angle_min), float(msg.angle_increment), len(ranges)), seconds(msg.header.stamp)


def odom_msg(pose: tuple[float, float, float], v: float, w: float, t: float, frame: str, child: str) -> Odometry:
    msg = Odometry()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp(t), frame, child
    p = msg.pose.pose
    p.position.x, p.position.y = float(pose[0]), float(pose[1])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quaternion_of(float(pose[2]))
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(v), float(w)
    return msg


def read_odom(msg: Odometry) -> tuple[tuple[float, float, float], float]:
    """((x, y, yaw) in the odom frame, stamp in seconds)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (p.x, p.y, yaw_of(q.x, q.y, q.z, q.w)), seconds(msg.header.stamp)


def goal_msg(x: float, y: float, t: float, frame: str = "odom") -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = stamp(t), frame
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.w = 1.0
    return msg


def twist_msg(v: float, w: float, stamped: bool, t: float = 0.0, frame: str = "base_link") -> Twist | TwistStamped:
    twist = Twist()
    twist.linear.x, twist.angular.z = float(v), float(w)
    if not stamped:
        return twist
    msg = TwistStamped()
    msg.header.stamp, msg.header.frame_id, msg.twist = stamp(t), frame, twist
    return msg


def read_twist(msg: Twist | TwistStamped) -> tuple[float, float]:
    """(v, omega) of a Twist or a TwistStamped."""
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return twist.linear.x, twist.angular.z


def clock_msg(t: float) -> Clock:
    return Clock(clock=stamp(t))


TWIST_TYPES = {False: Twist, True: TwistStamped}
