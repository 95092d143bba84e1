"""On a real ROS 2 graph (Fast DDS on the loopback interface, this test process's own domain): ros_world and the
evaluate stage's ROS 2 engine in separate processes give the evaluate stage's own episodes; the drive node's
safety (the world killed, SIGTERM) and its record and replay.

The tests run in file order on one ros_world process; the last one kills it.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time

import onnxruntime
import pytest
import torch

from pipeline import evaluate
from pipeline.cli import run_stage
from pipeline.models import OnnxPolicy
from tests.ros.conftest import compose, start, stop

# per start mode (origin, random): 20 episodes. The evaluate stage steps each mode's as one batch; below 16 (AVX2; 32
# with AVX-512) torch's atan2 takes each element alone, as the node's one robot does, while its vectorised kernel
# rounds 1 in 6 headings an ulp otherwise (measured here), which the loop would then amplify
EPISODES = 10
STALE_S, PERIOD = 0.5, 0.2
# The robot sees the env's observation bit for bit (ros_world casts the samples the policy's beams read along those
# beams' angles, and drives its env at the commanded velocities themselves), so the policy acts as in the env and
# nothing compounds; what is left is the engine reading each action back from the odometry's twist in float32,
# action_of(velocity(a)): for a0, (a0 + 1) rounded (<= 2**-24 * 2), times and divided by 0.11 (2 * 2**-24 relative,
# of a number < 2), minus 1 (<= 2**-25): at most 4.2e-7; for a1 two relative roundings, 1.2e-7. Measured 1.8e-7;
# before ros_world cast along the beams' own angles and moved at the velocities themselves, one ulp grew to 8e-3.
ACTION_ATOL = 1e-6


def test_ros_traffic_stays_on_this_machine():
    """tests/conftest.py confines every node a test starts (here and in children) to localhost and its own domain."""
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 100


def test_closed_loop_equals_the_evaluate_stage(world, run_tmp, monkeypatch):
    """evaluate.engine=ros2 against ros_world (lockstep, another process) runs the evaluate stage's 20 episodes: each
    with the same outcome and step count as evaluate.engine=env on the same engine, the same action at every step to
    ACTION_ATOL, and an eval.json of the same form that records its engine."""
    from pipeline.ros import engine

    got = {}
    real = engine.rollout

    def spy(cfg, env_cfg, episodes, seed, random_start):
        got[random_start] = real(cfg, env_cfg, episodes, seed, random_start)
        return got[random_start]

    monkeypatch.setattr(engine, "rollout", spy)
    # a loaded machine may take long to start ros_world (the fixture): its services are waited for up to 120 s
    cfg = compose(run_tmp, "evaluate.engine=ros2", "evaluate.ros2_timeout_s=120", f"evaluate.episodes={EPISODES}",
                  "evaluate.trajectories=1", f"evaluate.out_dir={run_tmp / 'artifacts' / 'eval-ros2'}")
    evaluate.run(cfg)
    doc = json.loads((run_tmp / "artifacts" / "eval-ros2" / "eval.json").read_text())
    assert doc["engine"] == "ros2" and set(doc["starts"]) == {"origin", "random"}

    policy = OnnxPolicy(onnxruntime.InferenceSession(str(run_tmp / "artifacts" / "run" / "policy.onnx"),
                                                     providers=["CPUExecutionProvider"]), None)
    worst, outcomes = [], []
    for name, start_mode in evaluate.start_modes(cfg).items():
        actions = []

        def recording(obs):
            actions.append(policy(obs).clamp(-1, 1))
            return actions[-1]

        seed = start_mode["seed_offset"] + int(cfg.seed)
        want, _ = evaluate.rollout(recording, cfg.env, EPISODES, seed, backend="batched",
                                   random_start=start_mode["random_start"])
        r, _ = got[start_mode["random_start"]]
        a = torch.stack(actions)  # [T, episodes, 2]
        for i in range(EPISODES):
            outcomes.append(evaluate.outcome(want, i))
            assert evaluate.outcome(r, i) == outcomes[-1], (name, i)
            steps = int(want["steps"][i])
            assert int(r["steps"][i]) == steps, (name, i)
            worst.append(float((r["actions"][i] - a[:steps, i]).abs().max()))
        assert doc["starts"][name]["success_rate"] == pytest.approx(float(want["success"].mean()))

    assert max(worst) < ACTION_ATOL, worst  # every step of every episode
    assert len(set(outcomes)) >= 2, outcomes  # the policy reaches goals and fails others


def _zero(c) -> bool:
    return c[1] == 0.0 and c[2] == 0.0


def _driving(run_tmp, listener, *overrides):
    """pipeline.drive started with the world paused; once its (stale) zeros reach the listener, the world runs, and
    this returns when the policy's first command arrives."""
    drive = start("pipeline.drive", run_tmp, *overrides)
    try:
        listener.wait(lambda: bool(listener.cmds) or drive.poll() is not None, 90, "pipeline.drive's first cmd_vel")
        listener.call("unpause")
        listener.wait(lambda: any(not _zero(c) for c in listener.cmds), 30, "a policy command")
    except BaseException:
        stop(drive, signal.SIGKILL)  # no node left running when the test fails here
        raise
    return drive


def test_drive_stops_on_sigterm_records_and_replays(world, run_tmp, listener_at, capsys):
    """pipeline.drive as its own process drives ros_world; the world paused mid-drive and drive sent SIGTERM: its last
    cmd_vel is zero, after a policy command; its bag replays to the same actions, offline."""
    bag = run_tmp / "bag"
    listener = listener_at([0.0, 0.0, 0.0])
    drive = _driving(run_tmp, listener, "drive.goal=[-1.2,1.1]", f"drive.record={bag}")
    try:
        listener.call("pause")  # no more states: the last command drive sent is the policy's (stale only after 0.5 s)
    finally:
        code, out, err = stop(drive, signal.SIGTERM)
    assert code == 0, err[-2000:]
    result = json.loads(out.strip().splitlines()[-1])
    assert result["signal"] == signal.SIGTERM and result["commands"]["policy"] >= 1, result
    listener.wait(lambda: _zero(listener.cmds[-1]), 5, "the last cmd_vel")
    # the zero came from the shutdown: right after a policy command, sooner than the watchdog could have sent one
    before, last = listener.cmds[-2], listener.cmds[-1]
    assert not _zero(before) and last[0] - before[0] < STALE_S, (listener.cmds[-3:], result)
    from pipeline import drive as drive_stage

    # the command line's own form, replay=<bag> (drive.replay), offline: no node, no graph
    proc = start("pipeline.drive", run_tmp, f"replay={bag}", "drive.goal=[-1.2,1.1]")
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        stop(proc)
    assert proc.returncode == 0, err[-2000:]
    replayed = json.loads(out.strip().splitlines()[-1])
    assert replayed["steps"] >= result["commands"]["policy"] and replayed["differ"] == 0, out
    # replayed towards another goal, the policy acts otherwise: each step that differs is printed, one line each
    capsys.readouterr()
    other = run_stage(drive_stage.run, compose(run_tmp, f"drive.replay={bag}", "drive.goal=[1.2,-1.2]"))
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("step ")]
    assert other["differ"] >= 1 and len(lines) == other["differ"] and other["first_differ"] == 0, lines
    assert lines[0].startswith("step 0 (stamp ") and "recorded action [" in lines[0] and "(policy)" in lines[0]


def test_killing_the_world_stops_the_robot_within_stale_s(world, run_tmp, listener_at):
    """The world killed mid-run: drive publishes zero within drive.stale_s plus one control period, and only zero
    after."""
    listener = listener_at([0.0, 0.0, 0.0])
    drive = _driving(run_tmp, listener, "drive.goal=[1.2,-1.2]")
    try:
        killed = time.monotonic()
        world.send_signal(signal.SIGKILL)
        world.wait()
        listener.wait(lambda: any(t > killed and _zero((t, v, w)) for t, v, w in listener.cmds), 5, "a zero")
        time.sleep(2 * PERIOD)
    finally:
        stop(drive, signal.SIGINT)
    after = [c for c in listener.cmds if c[0] > killed]
    zero_at = next(t for t, v, w in after if v == 0.0 and w == 0.0)
    # the last scan reached drive before the kill: stale at most stale_s after it, zero at the next period
    assert zero_at - killed <= STALE_S + PERIOD + 0.15, zero_at - killed
    assert all(_zero(c) for c in after if c[0] >= zero_at), after
    assert math.isfinite(zero_at)
