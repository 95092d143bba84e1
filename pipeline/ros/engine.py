"""evaluate.engine=ros2: the evaluate stage's own episodes (the same starts and goals, pipeline.evaluate.draw_episodes)
run through ROS 2 topics, the policy driven as pipeline.drive drives it, against a robot already on the graph.

Per episode, with Gazebo Classic's services (which pipeline.ros_world offers): pause_physics; the robot's `spawn`
parameter set to the start (lyapnav_world's); reset_simulation; the states still queued from before the pause taken;
the goal published on goal_pose and awaited on the node's drive/goal echo; the drive node's stale zero held back
until its next state (`DriveNode.hold`); unpause_physics. The episode's first state is the first scan and odometry
at the start pose stamped after the pause. Each state after it is one control step, judged by the env's rules on what the topics say:
the scan's beams (envs/scan.py) below collision_range, the odometry's distance to the goal below reach_distance,
max_episode_steps; the odometry's twist is the command the robot applied, the step's action and its turn rate
for the reward (envs/rewards.py).

A lockstep world (ros_world.lockstep=true) makes the episodes the evaluate stage's own, step for step (tests/ros/).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch
from nav_msgs.msg import Odometry
from omegaconf import DictConfig, OmegaConf
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Empty

from envs.config import ConfigError
from envs.observation import Task, goal_geometry
from envs.rewards import Reward, StepData
from envs.scan import beam_samples, convert_ranges
from pipeline import drive as drive_stage
from pipeline.outcomes import OUTCOMES
from pipeline.ros.drive_node import GOAL_ECHO, DriveNode
from pipeline.ros.graph import session
from pipeline.ros.messages import goal_msg, read_odom, read_scan
from pipeline.ros.sync import Pairer

WORLD_NODE = "lyapnav_world"
POSE_ATOL = 1e-4  # m and rad: the first state's pose is the start (float32 in the world, float64 on the wire)
# a paused world's queued states are all taken once this many spins in a row (each waiting up to DRAIN_WAIT_S) took
# none: a spin runs one ready callback, and a timer goes before the subscriptions of the same wait
DRAIN_SPINS, DRAIN_WAIT_S = 3, 0.05


class Episode:
    """One episode's record as the topics tell it."""

    def __init__(self, start: torch.Tensor, goal: torch.Tensor, after: float):
        self.start, self.goal, self.after = start, goal, after
        self.states: list[tuple[torch.Tensor, np.ndarray, tuple[float, float]]] = []  # (pose, beams, twist)
        self.outcome: str | None = None
        self.ret = 0.0


class Runner(Node):
    """Watches scan and odometry; runs the episodes' services and goals."""

    def __init__(self, cfg: DictConfig, task: Task, timeout_s: float):
        super().__init__("lyapnav_evaluate")
        d = cfg.drive
        self.task, self.timeout_s = task, timeout_s
        self.max_steps = int(cfg.env.max_episode_steps)
        self.reward = Reward(OmegaConf.to_container(cfg.env.reward, resolve=True))
        self.invalid_return, self.scan_topic = str(d.scan.invalid_return), str(d.topics.scan)
        self.pairer = Pairer(task.control_dt)
        self.shape, self.index = None, None
        self.latest = -math.inf  # the newest state's stamp
        self.heard = 0  # scans and odometry taken
        self.episode: Episode | None = None
        self.echo: tuple[float, float] | None = None
        self.create_subscription(LaserScan, self.scan_topic, self.on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, str(d.topics.odom), self.on_odom, 10)
        self.create_subscription(PoseStamped, GOAL_ECHO, self.on_echo,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.goal_pub = self.create_publisher(PoseStamped, str(d.topics.goal), 10)
        self.calls = {name: self.create_client(Empty, name)
                         for name in ("pause_physics", "unpause_physics", "reset_simulation")}
        self.params = AsyncParameterClient(self, WORLD_NODE)

    def on_echo(self, msg: PoseStamped) -> None:
        self.echo = (msg.pose.position.x, msg.pose.position.y)

    def on_scan(self, msg: LaserScan) -> None:
        self.heard += 1
        ranges, shape, stamp = read_scan(msg)
        self._state(self.pairer.scan(stamp, (ranges, shape)))

    def on_odom(self, msg: Odometry) -> None:
        self.heard += 1
        pose, stamp = read_odom(msg)
        self._state(self.pairer.odometry(stamp, (pose, (msg.twist.twist.linear.x, msg.twist.twist.angular.z))))

    def _state(self, pair) -> None:
        if pair is None:
            return
        (ranges, shape), (pose, twist), stamp = pair
        self.latest = max(self.latest, stamp)
        ep = self.episode
        if ep is None or ep.outcome is not None:
            return
        p = torch.tensor([pose], dtype=torch.float32)
        if not ep.states:  # waiting for the episode's first state: at the start, after the pause
            gap = (p[0] - ep.start).abs()
            gap[2] = abs(math.remainder(float(gap[2]), 2 * math.pi))
            if stamp <= ep.after or float(gap.max()) > POSE_ATOL:
                return
        if shape != self.shape:
            self.index, self.shape = beam_samples(shape, self.task.beam_angles.double().numpy(), self.scan_topic), shape
        beams = convert_ranges(ranges, self.index, self.task.range_min, self.task.range_max, self.invalid_return)
        ep.states.append((p[0], beams, twist))
        if len(ep.states) > 1:
            self._judge(ep)

    def _judge(self, ep: Episode) -> None:
        """The env's rules at the newest state: reward, collision, goal, timeout (NavVecEnv.step's order)."""
        (p0, _, _), (prev, _, _), (pose, beams, twist) = ep.states[0], ep.states[-2], ep.states[-1]
        g = ep.goal[None]
        d, heading = goal_geometry(pose[None], g)
        d_prev, _ = goal_geometry(prev[None], g)
        d0, _ = goal_geometry(p0[None], g)
        collision = torch.tensor([float(beams.min()) < self.task.collision_range])
        reached = d < self.task.reach
        s = StepData(heading, d, d_prev, d0, torch.tensor([twist[1]], dtype=torch.float32), reached, collision,
                     self.task.v_max, self.task.control_dt)
        ep.ret += float(self.reward(s)[0][0])
        steps = len(ep.states) - 1
        if bool(reached):
            ep.outcome = "success"
        elif bool(collision):
            ep.outcome = "collision"
        elif steps >= self.max_steps:
            ep.outcome = "timeout"


def _wait(executor, runner: Runner, done, what: str) -> None:
    end = time.monotonic() + runner.timeout_s
    while not done():
        if time.monotonic() > end:
            raise ConfigError(f"evaluate.engine = 'ros2' is invalid here: {what} did not happen within "
                              f"evaluate.ros2_timeout_s = {runner.timeout_s:g} s; start the robot first (python -m "
                              "pipeline.ros_world, lockstep) on this ROS_DOMAIN_ID.")
        executor.spin_once(timeout_sec=0.01)


def _call(executor, runner: Runner, future, what: str) -> Any:
    _wait(executor, runner, future.done, what)
    return future.result()


def _drain(executor, runner: Runner, node: DriveNode) -> None:
    """Spin until every state the world sent before its pause is taken, by the runner and the drive node alike:
    DRAIN_SPINS spins in a row that took no scan or odometry, and DRAIN_WAIT_S since the last. An executor takes one
    message per subscription per wait, so states queued while the process was busy would otherwise still arrive after
    the goal, be judged as the episode's (at a start the robot already stood on) and drive the resumed world with
    their commands."""
    quiet, last = 0, time.monotonic()
    while quiet < DRAIN_SPINS or time.monotonic() - last < DRAIN_WAIT_S:
        before = (runner.heard, dict(node.seen))
        executor.spin_once(timeout_sec=DRAIN_WAIT_S)
        if (runner.heard, node.seen) == before:
            quiet += 1
        else:
            quiet, last = 0, time.monotonic()


def _episode(executor, runner: Runner, node: DriveNode, start: torch.Tensor, goal: torch.Tensor) -> Episode:
    """One episode: pause, place, drain, goal, unpause, and the states until its end."""
    srv = runner.calls
    for name, client in srv.items():
        _wait(executor, runner, lambda c=client: c.service_is_ready(), f"the robot's {name} service")
    _call(executor, runner, srv["pause_physics"].call_async(Empty.Request()), "pause_physics")
    _wait(executor, runner, lambda: runner.params.services_are_ready(), f"{WORLD_NODE}'s parameter services")
    spawn = Parameter("spawn", Parameter.Type.DOUBLE_ARRAY, [float(v) for v in start])
    _call(executor, runner, runner.params.set_parameters([spawn]), f"setting {WORLD_NODE}'s spawn")
    _call(executor, runner, srv["reset_simulation"].call_async(Empty.Request()), "reset_simulation")
    _drain(executor, runner, node)
    want = (float(goal[0]), float(goal[1]))
    runner.echo = None
    runner.goal_pub.publish(goal_msg(*want, 0.0))
    _wait(executor, runner, lambda: runner.echo == want, "the drive node's goal echo")
    ep = runner.episode = Episode(start, goal, runner.latest)
    node.hold()
    _call(executor, runner, srv["unpause_physics"].call_async(Empty.Request()), "unpause_physics")
    count = len(ep.states)
    end = time.monotonic() + runner.timeout_s
    while ep.outcome is None:  # a robot that stops publishing for ros2_timeout_s fails the evaluation
        executor.spin_once(timeout_sec=0.01)
        if len(ep.states) != count:
            count, end = len(ep.states), time.monotonic() + runner.timeout_s
        elif time.monotonic() > end:
            _wait(executor, runner, lambda: False, f"the robot's next state (episode step {max(count - 1, 0)})")
    runner.episode = None
    return ep


def rollout(cfg: DictConfig, env_cfg: DictConfig, episodes: int, seed: int, random_start: bool):
    """The evaluate stage's episodes (pipeline.evaluate.rollout's form: per-episode tensors and [T, episodes, 2]
    paths), run one after another on the graph; also "actions", each episode's [steps, 2] applied actions."""
    from pipeline.evaluate import draw_episodes

    env, starts, goals = draw_episodes(env_cfg, episodes, seed, str(cfg.evaluate.backend), random_start)
    env.close()
    task = Task.from_cfg(env_cfg)
    e = cfg.evaluate
    run_dir = e.run_dir or cfg.train.run_dir
    dcfg = OmegaConf.merge(cfg, {"drive": {"run_dir": str(run_dir), "model_uri": e.model_uri, "goal": None,
                                           "use_sim_time": False, "record": None, "replay": None}})
    ctl = drive_stage.Controller(task, drive_stage.load_onnx(dcfg, "evaluate"), drive_stage.check_drive(dcfg)["limits"],
                                 str(cfg.drive.scan.invalid_return), str(cfg.drive.topics.scan))
    record = []
    with session() as (executor, _, stop):
        runner = Runner(dcfg, task, float(e.ros2_timeout_s))
        node = DriveNode(dcfg, ctl, stop, name="lyapnav_evaluate_drive")
        for n in (runner, node):
            executor.add_node(n)
        try:
            for i in range(episodes):
                record.append(_episode(executor, runner, node, starts[i], goals[i]))
            _call(executor, runner, runner.calls["pause_physics"].call_async(Empty.Request()), "pause_physics")
        finally:
            node.halt(ack_s=0.1)
            for n in (runner, node):
                executor.remove_node(n)
                n.destroy_node()
    return _result(record, starts, goals, task)


def _result(record: list[Episode], starts: torch.Tensor, goals: torch.Tensor, task: Task):
    n = len(record)
    r = {k: torch.zeros(n) for k in (*OUTCOMES, "steps", "path", "return")}  # evaluate.rollout's keys
    length = max(len(ep.states) for ep in record)
    paths = torch.zeros(length, n, 2)
    actions = []
    for i, ep in enumerate(record):
        xy = torch.stack([p[:2] for p, _, _ in ep.states])
        r[ep.outcome][i] = 1.0
        r["steps"][i] = len(ep.states) - 1
        r["path"][i] = float(torch.hypot(*(xy[1:] - xy[:-1]).T).sum())
        r["return"][i] = ep.ret
        paths[:, i] = torch.cat([xy, xy[-1:].expand(length - len(xy), 2)])
        v = torch.tensor([tw[0] for _, _, tw in ep.states[1:]], dtype=torch.float32)
        w = torch.tensor([tw[1] for _, _, tw in ep.states[1:]], dtype=torch.float32)
        actions.append(task.action_of(v, w))
    r["d_start"] = torch.hypot(*(goals - starts[:, :2]).T)
    r["goals"], r["layouts"], r["actions"] = goals, None, actions
    return r, paths
