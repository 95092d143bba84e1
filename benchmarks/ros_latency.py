"""pipeline.drive on a ROS 2 graph: latency from a scan to its cmd_vel, and the lockstep closed loop's control steps/s.

    python benchmarks/ros_latency.py [--run-dir <train run dir>] [--scans 300] [--seconds 20]
    python benchmarks/ros_latency.py --smoke --report /tmp/b.md        # seconds: that it runs, no figures

Latency: pipeline.drive in its own process (the policy.onnx of --run-dir, default the tests' shipped policy) and a
probe node here that publishes an odometry and then an LDS-01 scan (360 samples, free space) at the LiDAR's 5 Hz,
each pair one control period later in stamp time, and times each scan's publish to its cmd_vel's arrival: p50 and
p99 over --scans scans, which must sit far inside the 200 ms control period.

Lockstep: pipeline.ros_world (lockstep, batched engine, stage 2) and pipeline.drive (a goal across the arena), each
its own process; the probe counts /clock over --seconds after a warm-up: control steps per second of the closed
loop (world step, scan and odometry out, pairing, observation, policy, cmd_vel back).

All of it on the loopback interface: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of its own unless
the caller set them. Writes the section `ros` of reports/benchmarks.md (or --report).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # benchmarks/ is not an installed package

from benchmarks import common  # noqa: E402

SHIPPED = ROOT / "tests" / "ros" / "data"


def _start(module: str, *overrides: str) -> subprocess.Popen:
    env = {**os.environ, **common.THREAD_ENV, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", module, *overrides], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def _stop(proc: subprocess.Popen) -> dict:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    lines = [ln for ln in (out or "").splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else {}


def _wait(executor, condition, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise SystemExit(f"error: {what} did not happen within {timeout:g} s.")
        executor.spin_once(timeout_sec=0.005)


@contextmanager
def _probe(name: str):
    """This benchmark's own node on the graph: (executor, node), all of it shut down on exit."""
    import rclpy

    from pipeline.ros.graph import session

    with session(lambda: rclpy.create_node(name)) as (executor, (node,), _):
        yield executor, node


def latency(run_dir: Path, scans: int, rate_hz: float, artifacts: Path) -> list[float]:
    """Seconds from each scan's publish to its cmd_vel's arrival."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan

    from envs.scan import ScanShape
    from pipeline.ros.messages import odom_msg, scan_msg

    drive = _start("pipeline.drive", f"artifacts_dir={artifacts}", f"drive.run_dir={run_dir}",
                   "drive.goal=[1.2,0.0]")
    with _probe("lyapnav_bench_probe") as (executor, node):
        got: list[float] = []
        node.create_subscription(Twist, "cmd_vel", lambda m: got.append(time.perf_counter()), 10)
        scan_pub = node.create_publisher(LaserScan, "scan", 10)
        odom_pub = node.create_publisher(Odometry, "odom", 10)
        shape, free = ScanShape(0.0, 2 * math.pi / 360, 360), np.full(360, 2.0, dtype=np.float32)
        out: list[float] = []
        try:
            _wait(executor, lambda: scan_pub.get_subscription_count() > 0 and odom_pub.get_subscription_count() > 0,
                  120, "pipeline.drive subscribing")
            for k in range(scans + 5):  # the first 5: warm-up (discovery, onnxruntime's first runs)
                t = 0.2 * (k + 1)
                got.clear()
                odom_pub.publish(odom_msg((0.0, 0.0, 0.0), 0.0, 0.0, t, "odom", "base_footprint"))
                msg = scan_msg(free, shape, t, "base_scan", 0.12, 3.5, 0.2)
                sent = time.perf_counter()
                scan_pub.publish(msg)
                _wait(executor, lambda: bool(got), 5, f"a cmd_vel for scan {k}")
                if k >= 5:
                    out.append(got[0] - sent)
                end = sent + 1.0 / rate_hz
                while time.perf_counter() < end:
                    executor.spin_once(timeout_sec=max(0.0, end - time.perf_counter()))
        finally:
            _stop(drive)
    return out


def lockstep(run_dir: Path, seconds: float, artifacts: Path) -> tuple[float, dict]:
    """(control steps per second of ros_world + drive in lockstep, drive's command counts)."""
    from rosgraph_msgs.msg import Clock

    world = _start("pipeline.ros_world", f"artifacts_dir={artifacts}")
    drive = _start("pipeline.drive", f"artifacts_dir={artifacts}", f"drive.run_dir={run_dir}",
                   "drive.goal=[1.2,-1.2]")
    with _probe("lyapnav_bench_clock") as (executor, node):
        ticks: list[float] = []
        node.create_subscription(Clock, "/clock", lambda m: ticks.append(time.perf_counter()), 100)
        try:
            _wait(executor, lambda: len(ticks) >= 20, 120, "the closed loop running")
            warm = time.perf_counter() + min(2.0, seconds)
            _wait(executor, lambda: time.perf_counter() >= warm, seconds + 10, "the warm-up")
            start, n0 = time.perf_counter(), len(ticks)
            _wait(executor, lambda: time.perf_counter() >= start + seconds, seconds + 10, "the window")
            rate = (len(ticks) - n0) / (time.perf_counter() - start)
        finally:
            counts = _stop(drive).get("commands", {})
            _stop(world)
    return rate, counts


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=SHIPPED, help="a train run dir with policy.onnx")
    ap.add_argument("--scans", type=int, default=300, help="timed scans (at --rate-hz)")
    ap.add_argument("--rate-hz", type=float, default=5.0, help="scans per second (the LDS-01: 5)")
    ap.add_argument("--seconds", type=float, default=20.0, help="lockstep window (s)")
    ap.add_argument("--smoke", action="store_true", help="a few scans and seconds: that it runs")
    ap.add_argument("--report", type=Path, default=None, help="markdown file (default reports/benchmarks.md)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.scans, args.rate_hz, args.seconds = 10, 20.0, 2.0
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    with tempfile.TemporaryDirectory(prefix="lyapnav-ros-bench-") as tmp:
        lat = latency(args.run_dir.resolve(), args.scans, args.rate_hz, Path(tmp))
        rate, counts = lockstep(args.run_dir.resolve(), args.seconds, Path(tmp))
    ms = np.asarray(lat) * 1e3
    rows = [["latency scan -> cmd_vel, p50 (ms)", f"{np.percentile(ms, 50):.2f}"],
            ["latency scan -> cmd_vel, p99 (ms)", f"{np.percentile(ms, 99):.2f}"],
            ["latency, max (ms)", f"{ms.max():.2f}"],
            ["scans timed", str(len(ms))],
            ["lockstep control steps/s (ros_world + drive)", f"{rate:.1f}"],
            ["drive's commands in that run", ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))]]
    body = "\n".join([
        "## pipeline.drive on a ROS 2 graph (latency, lockstep rate)", "",
        f"Command: `{common.command_line()}`", "", common.machine_line(), "",
        common.markdown_table(["measure", "value"], rows), "",
        "The control period is 200 ms (the LDS-01's 5 Hz); the latency is the node's whole path: DDS in, pairing, "
        "scan conversion, observation, onnxruntime, cmd_vel out. Lockstep steps/s is how fast the closed loop runs "
        "when nothing waits for wall time (the ROS 2 evaluation engine's speed); once drive reaches its goal it "
        "sends zeros without running the policy (the commands row counts each path), so most of that window's steps "
        "skip onnxruntime, which the latency rows include.",
    ])
    path = common.write_section("ros", body, args.report)
    print(json.dumps({"report": str(path), "latency_p50_ms": float(np.percentile(ms, 50)),
                      "latency_p99_ms": float(np.percentile(ms, 99)), "lockstep_steps_per_s": rate}))


if __name__ == "__main__":
    main()
