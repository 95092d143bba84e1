"""ROS 2 test fixtures: the shipped policy as a train run dir, configs, a ros_world process, a listening node.

tests/ros/data/policy.onnx and policy.pt: PPO without shaping, 600 episodes in stage 2 (a 200-step timeout), trained by
    python -m pipeline.train experiment=smoke algo=ppo shaping=none train.episodes=600 train.num_envs=16 \
        env.max_episode_steps=200 algo.num_steps_per_env=64 tracking.model=none
(about 3 minutes here, too slow for each CI run). In smoke's 40-step episodes it reaches some goals, times out on
others and collides on some: every outcome a test can compare.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"


def overrides(tmp: Path, *extra: str) -> list[str]:
    return ["experiment=smoke", f"artifacts_dir={tmp / 'artifacts'}", f"train.run_dir={tmp / 'artifacts' / 'run'}",
            f"tracking.uri=sqlite:///{tmp / 'mlflow.db'}", "evaluate.backend=batched", *extra]


def compose(tmp: Path, *extra: str):
    from pipeline import params

    return params.config(overrides(tmp, *extra))


@pytest.fixture(scope="module")
def run_tmp(tmp_path_factory) -> Path:
    """A tmp folder whose artifacts/run holds the shipped policy (policy.onnx, policy.pt)."""
    tmp = tmp_path_factory.mktemp("ros")
    (tmp / "artifacts" / "run").mkdir(parents=True)
    for f in ("policy.onnx", "policy.pt"):
        shutil.copy(DATA / f, tmp / "artifacts" / "run" / f)
    return tmp


def start(module: str, tmp: Path, *extra: str) -> subprocess.Popen:
    """`python -m <module>` with the test's overrides, in the test's ROS domain (os.environ, tests/conftest.py)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"]
    return subprocess.Popen([sys.executable, "-m", module, *overrides(tmp, *extra)], cwd=tmp, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 20) -> tuple[int, str, str]:
    """Signal `proc` (if alive) and reap it: (exit status, stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def world(run_tmp):
    """ros_world (lockstep, batched engine, smoke's stage 2) for the module's tests; killed at the end."""
    proc = start("pipeline.ros_world", run_tmp)
    yield proc
    stop(proc)


class Listener:
    """tests/ros/listen.py as a process: ros_world's robot put at `spawn`, paused; its cmd_vel lines (monotonic s,
    v, omega) collected by a thread; `call("pause" | "unpause")` the world's service."""

    def __init__(self, spawn: list[float]):
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("listen.py")), *map(str, spawn)],
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.cmds: list[tuple[float, float, float]] = []
        self.acks: list[str] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            words = line.split()
            if len(words) == 3:
                self.cmds.append(tuple(float(x) for x in words))
            elif words:
                self.acks.append(words[0])

    def call(self, name: str, timeout: float = 30) -> None:
        n = self.acks.count(f"{name}d")
        self.proc.stdin.write(f"{name}\n")
        self.proc.stdin.flush()
        self.wait(lambda: self.acks.count(f"{name}d") > n, timeout, f"the world's {name}")

    def wait(self, condition, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            time.sleep(0.005)

    def close(self) -> None:
        stop(self.proc)
        self.thread.join(timeout=5)


@pytest.fixture
def listener_at():
    """listener_at([x, y, yaw]): ros_world's robot put there, paused, and cmd_vel listened to."""
    made = []

    def make(spawn: list[float]) -> Listener:
        made.append(Listener(spawn))
        made[-1].wait(lambda: "ready" in made[-1].acks, 60, "the listener reaching ros_world's services")
        return made[-1]

    yield make
    for node in made:
        node.close()
