"""Record and replay (drive.record, drive.replay): a run's /scan, /odom, /goal_pose and /cmd_vel as a rosbag2
(mcap or sqlite3, written and read by rosbags; the messages serialised by rclpy, as rosbag2 stores them), and the
policy run over a bag's scans and odometry, offline, to show where its actions differ from the recorded ones."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from omegaconf import DictConfig
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import LaserScan

from envs.config import require
from pipeline.drive import Controller
from pipeline.ros.messages import TWIST_TYPES, read_odom, read_scan, read_twist
from pipeline.ros.sync import Pairer

PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
# the bag's topics and their types (cmd_vel's by drive.stamped); rosbags takes the message definitions from jazzy's
TYPES = {"scan": "sensor_msgs/msg/LaserScan", "odom": "nav_msgs/msg/Odometry", "goal_pose": "geometry_msgs/msg/PoseStamped"}
TWIST_NAMES = {False: "geometry_msgs/msg/Twist", True: "geometry_msgs/msg/TwistStamped"}


class Recorder:
    """A rosbag2 being written: one connection per topic, each message at its receive time (ns)."""

    def __init__(self, path: str, storage: str, stamped: bool):
        store = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(Path(path), version=Writer.VERSION_LATEST, storage_plugin=PLUGINS[storage])
        self.writer.open()
        types = {**TYPES, "cmd_vel": TWIST_NAMES[stamped]}
        self.conn = {t: self.writer.add_connection(f"/{t}", name, typestore=store) for t, name in types.items()}

    def write(self, topic: str, msg: Any, t_ns: int) -> None:
        self.writer.write(self.conn[topic], int(t_ns), serialize_message(msg))

    def close(self) -> None:
        self.writer.close()


def _messages(path: str):
    """(topic without '/', message) in the bag's order."""
    classes = {"scan": LaserScan, "odom": Odometry, "goal_pose": PoseStamped, **{
        name: TWIST_TYPES[stamped] for stamped, name in ((False, "Twist"), (True, "TwistStamped"))}}
    with Reader(Path(path)) as reader:
        for conn, _, raw in reader.messages():
            topic = conn.topic.lstrip("/")
            kind = conn.msgtype.rsplit("/", 1)[-1] if topic == "cmd_vel" else topic
            if kind in classes:
                yield topic, deserialize_message(bytes(raw), classes[kind])


def replay(cfg: DictConfig, ctl: Controller) -> dict[str, Any]:
    """The policy over drive.replay's scans and odometry, paired as the node pairs them; each paired step's command
    is compared with the cmd_vel the node recorded right after it. Prints one line per step that differs."""
    atol, pairer = float(cfg.drive.replay_atol), Pairer(ctl.task.control_dt)
    steps, differ, expect = 0, [], None
    for topic, msg in _messages(str(cfg.drive.replay)):
        pair = None
        if topic == "goal_pose":
            ctl.goal = (float(msg.pose.position.x), float(msg.pose.position.y))
        elif topic == "scan":
            ranges, shape, stamp = read_scan(msg)
            pair = pairer.scan(stamp, (ranges, shape))
        elif topic == "odom":
            pose, stamp = read_odom(msg)
            pair = pairer.odometry(stamp, pose)
        elif topic == "cmd_vel" and expect is not None:
            (k, stamp, cmd) = expect
            recorded = ctl.task.action_of(*(torch.tensor([x]) for x in read_twist(msg)))[0].numpy()
            now = ctl.task.action_of(torch.tensor([cmd.v]), torch.tensor([cmd.w]))[0].numpy()
            if np.abs(recorded - now).max() > atol:
                differ.append(k)
                print(f"step {k} (stamp {stamp:.3f} s): recorded action [{recorded[0]:+.5f}, {recorded[1]:+.5f}], "
                      f"the policy now [{now[0]:+.5f}, {now[1]:+.5f}] ({cmd.reason})")
            expect = None
        if pair is not None:
            (ranges, shape), pose, stamp = pair
            expect = (steps, stamp, ctl.act(ranges, shape, pose))
            steps += 1
    require(steps > 0, "drive.replay", str(cfg.drive.replay), "holds no scan paired with odometry to replay")
    print(f"replayed {steps} control steps of {cfg.drive.replay}: {len(differ)} differ by more than "
          f"drive.replay_atol = {atol:g}")
    return {"steps": steps, "differ": len(differ), "first_differ": differ[0] if differ else None}
