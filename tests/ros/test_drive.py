"""pipeline.drive's rules: the Controller by hand (no graph), then the node on a graph in this process, fed scans with
NaN and 0.0 bursts and a scan it must refuse; and without the ros extra, one sentence and exit 2."""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pytest
import torch

import envs
from envs.config import ConfigError
from envs.observation import Task
from envs.scan import ScanShape
from pipeline import drive
from pipeline.cli import run_stage
from tests.ros.conftest import compose

LDS01 = ScanShape(0.0, math.radians(1.0), 360)


class Fixed:
    """A policy that always answers `action` (and counts its calls)."""

    def __init__(self, action):
        self.action, self.calls = np.asarray([action], dtype=np.float32), 0

    def __call__(self, obs):
        self.calls += 1
        return self.action


def controller(action, invalid="range_max", limits=(0.22, 2.84)):
    return drive.Controller(Task.from_cfg(envs.load_env_cfg()), Fixed(action), limits, invalid)


def free_scan(r: float = 2.0) -> np.ndarray:
    return np.full(360, r, dtype=np.float32)


def test_the_controller_by_hand():
    ctl = controller([0.0, 0.5])
    # no goal: zero, the policy never asked
    assert (ctl.act(free_scan(), LDS01, (0.0, 0.0, 0.0)).reason, ctl.policy.calls) == ("no goal", 0)
    ctl.goal = (1.0, 0.0)
    cmd = ctl.act(free_scan(), LDS01, (0.0, 0.0, 0.0))
    # a = (0, 0.5): v = 0 + (0 + 1) * 0.11 = 0.11 m/s, omega = 0.5 * 2.84 = 1.42 rad/s
    assert cmd.reason == "policy" and cmd.v == pytest.approx(0.11) and cmd.w == pytest.approx(1.42)
    # an obstacle at 0.125 m on beam 5 (75 degrees): below collision_range 0.13, zero
    scan = free_scan()
    scan[75] = 0.125
    assert ctl.act(scan, LDS01, (0.0, 0.0, 0.0)).reason == "collision"
    # 0.19 m from the goal (< reach 0.20): zero, and the goal is done
    assert ctl.act(free_scan(), LDS01, (0.81, 0.0, 1.0)).reason == "goal reached" and ctl.goal is None
    # a policy past its range and limits tighter than the env's: clipped to drive.limits
    ctl = controller([5.0, -9.0], limits=(0.1, 1.0))
    ctl.goal = (1.0, 0.0)
    cmd = ctl.act(free_scan(), LDS01, (0.0, 0.0, 0.0))
    assert (cmd.v, cmd.w) == (0.1, -1.0)
    # a NaN action: zero
    ctl = controller([math.nan, 0.0])
    ctl.goal = (1.0, 0.0)
    assert ctl.act(free_scan(), LDS01, (0.0, 0.0, 0.0)).reason == "not finite"


def test_pairing_by_hand():
    """A scan pairs with the odometry within half a period of its stamp, whichever arrives second, once."""
    from pipeline.ros.sync import Pairer

    p = Pairer(0.2)
    assert p.scan(0.2, "s1") is None  # no odometry yet
    assert p.odometry(0.05, "o0") is None  # 0.15 s from the scan: more than half a period
    assert p.odometry(0.19, "o1") == ("s1", "o1", 0.2)
    assert p.scan(0.2, "s1 again") is None  # a lockstep world's republish of the same step: skipped
    assert p.scan(0.3, "too soon") is None  # 0.1 s after the last paired one (< 0.75 period)
    assert p.scan(0.4, "s2") is None  # its odometry (0.19) is too old: wait for the next
    assert p.odometry(0.45, "o2") == ("s2", "o2", 0.4)  # 0.05 s after the scan: paired
    # a clock sent back (Gazebo's reset): the scan waits for odometry of its own time
    assert p.scan(0.1, "after a reset") is None and p.odometry(0.1, "o3") == ("after a reset", "o3", 0.1)


def test_bursts_of_nan_and_zero_give_finite_clipped_commands_on_a_graph(run_tmp):
    """A robot node in this process publishes scans with NaN and 0.0 bursts (and infs) and odometry; pipeline.drive's
    node answers each with a finite command within the Burger's limits, the policy still driving (LDS-01 rule)."""
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan

    from pipeline.ros.drive_node import DriveNode
    from pipeline.ros.graph import session
    from pipeline.ros.messages import odom_msg, read_twist, scan_msg

    cfg = compose(run_tmp, "drive.goal=[1.2,0.3]")
    ctl = drive.controller(cfg)
    rng = np.random.default_rng(0)
    scans = []
    for k in range(12):
        s = np.full(360, 1.5, dtype=np.float32)
        s[rng.choice(360, 120, replace=False)] = [math.nan, 0.0, math.inf][k % 3]  # a third of the samples
        if k == 5:
            s[:] = math.nan  # the whole scan
        if k == 6:
            s[:] = 0.0
        scans.append(s)
    got = []
    with session() as (executor, _, stop):
        node = DriveNode(cfg, ctl, stop)
        robot = rclpy.create_node("lyapnav_test_robot")  # a second node of this process: the robot
        scan_pub = robot.create_publisher(LaserScan, "scan", 10)
        odom_pub = robot.create_publisher(Odometry, "odom", 10)
        robot.create_subscription(Twist, "cmd_vel", lambda m: got.append(read_twist(m)), 10)
        for n in (node, robot):
            executor.add_node(n)
        end = time.monotonic() + 30
        while scan_pub.get_subscription_count() == 0 or odom_pub.get_subscription_count() == 0:
            assert time.monotonic() < end
            executor.spin_once(timeout_sec=0.02)
        for k, s in enumerate(scans):
            t = 0.2 * (k + 1)
            odom_pub.publish(odom_msg((0.0, 0.0, 0.0), 0.0, 0.0, t, "odom", "base_footprint"))
            scan_pub.publish(scan_msg(s, LDS01, t, "base_scan", 0.12, 3.5, 0.2))
            before = node.counts["policy"]
            end = time.monotonic() + 10
            while node.counts["policy"] == before:
                assert time.monotonic() < end, f"no command for scan {k}"
                executor.spin_once(timeout_sec=0.01)
        node.halt(ack_s=0.2)
        end = time.monotonic() + 10
        while not got or got[-1] != (0.0, 0.0):
            assert time.monotonic() < end, got[-3:]
            executor.spin_once(timeout_sec=0.01)
        robot.destroy_node()
    assert node.counts["policy"] == len(scans) and len(got) >= len(scans)
    assert all(math.isfinite(v) and math.isfinite(w) and abs(v) <= 0.22 and abs(w) <= 2.84 for v, w in got), got


def test_a_scan_that_cannot_give_the_beams_stops_the_node_in_one_sentence(run_tmp):
    from pipeline.ros.drive_node import DriveNode
    from pipeline.ros.graph import session, spin
    from pipeline.ros.messages import odom_msg, scan_msg

    cfg = compose(run_tmp, "drive.goal=[1.2,0.3]")
    ctl = drive.controller(cfg)
    with session() as (executor, _, stop):
        node = DriveNode(cfg, ctl, stop)
        executor.add_node(node)
        node.on_odom(odom_msg((0.0, 0.0, 0.0), 0.0, 0.0, 0.2, "odom", "base_footprint"))
        half = ScanShape(-math.pi / 2, math.radians(1), 181)  # 180 degrees, front only
        node.on_scan(scan_msg(np.full(181, 1.0), half, 0.2, "base_scan", 0.12, 3.5, 0.2))
        with pytest.raises(ConfigError, match="topic 'scan' is invalid: its scan covers 181 samples from -90.0"):
            spin(executor, stop, 5)
        node.halt(ack_s=0.1)


def test_drive_without_the_ros_extra_names_the_install(run_tmp, monkeypatch, capsys):
    for name in ("rclpy", "geometry_msgs", "geometry_msgs.msg"):
        monkeypatch.setitem(sys.modules, name, None)  # import rclpy raises ImportError, as without the extra
    with pytest.raises(SystemExit) as exit_:
        run_stage(drive.run, compose(run_tmp))
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1, err
    assert err[0].startswith("error: python -m pipeline.drive is invalid here: it needs ROS 2's Python client")
    assert 'pip install -e ".[ros]"' in err[0] and err[0].endswith(".")


def test_task_clip_matches_the_env(run_tmp):
    """The node's clip limits default to the Burger's, the env's own: the policy's range maps inside them."""
    cfg = compose(run_tmp)
    assert (cfg.drive.limits.v_max, cfg.drive.limits.w_max) == (cfg.env.robot.v_max, cfg.env.robot.w_max)
    v, w = Task.from_cfg(cfg.env).velocity(torch.tensor([[1.0, -1.0]]))
    assert (float(v), float(w)) == pytest.approx((0.22, -2.84))


class Recording:
    """A policy that answers `action` and keeps each observation it was given."""

    def __init__(self, action):
        self.action, self.seen = np.asarray([action], dtype=np.float32), []

    def __call__(self, obs):
        self.seen.append(obs.clone())
        return self.action


def test_ros_world_gives_the_envs_own_observation_and_motion_bit_for_bit(run_tmp):
    """No graph: ros_world's scan (the LDS-01's 360 samples) and odometry, through the messages and the node's
    conversion, give the evaluate stage's env its own observation at its random starts exactly, and one step at the
    commanded velocities puts the robot where the env's step at the action does (tests/ros/test_graph.py closes the
    loop on a graph)."""
    from pipeline.evaluate import draw_episodes
    from pipeline.ros.messages import odom_msg, read_odom, read_scan, read_twist, scan_msg, twist_msg
    from pipeline.ros_world import FAR_GOAL, LDS01 as WORLD_SCAN, lds01_ranges, world_env

    cfg = compose(run_tmp)
    n = 6
    env, starts, goals = draw_episodes(cfg.env, n, 3, "batched", True)
    want = env.reset_to(starts, goals)["policy"]
    actions = torch.linspace(-0.9, 0.95, 2 * n).reshape(n, 2)
    env.step(actions)
    world = world_env(cfg, "batched")
    task = Task.from_cfg(cfg.env)
    for i in range(n):
        world.reset_to(starts[i:i + 1], torch.tensor([FAR_GOAL]))
        ctl = drive.Controller(task, Recording(actions[i].tolist()), (0.22, 2.84), "range_max")
        ctl.goal = tuple(goals[i].tolist())
        ranges, shape, _ = read_scan(scan_msg(lds01_ranges(world), WORLD_SCAN, 0.0, "s", 0.12, 3.5, 0.2))
        pose, _ = read_odom(odom_msg(tuple(world.pose[0].tolist()), 0.0, 0.0, 0.0, "o", "b"))
        cmd = ctl.act(ranges, shape, pose)
        assert torch.equal(ctl.policy.seen[0][0], want[i]), (i, ctl.policy.seen[0][0] - want[i])
        v, w = read_twist(twist_msg(cmd.v, cmd.w, False))
        world.move(torch.tensor([v], dtype=torch.float32), torch.tensor([w], dtype=torch.float32))
        assert torch.equal(world.pose[0], env.pose[i]), (i, world.pose[0] - env.pose[i])
    # the samples the policy's 24 uniform beams read are cast along the beams' own angles; the rest at k * 1 degree
    samples = envs.observation.beam_angles(360, "uniform")
    assert torch.equal(world.beam_angles[::15], task.beam_angles) and not torch.equal(samples[::15], task.beam_angles)
    assert torch.equal(world.beam_angles[1:15], samples[1:15])


def test_replay_is_short_for_drive_replay():
    """pipeline.drive's command line writes its short key out (pipeline.cli.expand_aliases), Hydra's prefixes kept;
    anything else, a flag's bare value included, passes as it was."""
    from pipeline.cli import expand_aliases

    args = ["replay=/bags/run 1", "+replay=b", "~replay", "drive.replay=c", "replayed=d", "env.replay=e",
            "--config-name", "replay", "drive.goal=[1,2]"]
    assert expand_aliases(args, drive.ALIASES) == [
        "drive.replay=/bags/run 1", "+drive.replay=b", "~drive.replay", "drive.replay=c", "replayed=d", "env.replay=e",
        "--config-name", "replay", "drive.goal=[1,2]"]
