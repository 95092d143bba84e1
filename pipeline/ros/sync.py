"""Pairing a scan with the odometry of the same instant, and one control step per period: pure Python, so the
node (pipeline/drive.py) and the evaluation engine (pipeline/ros/engine.py) pair messages by one rule.

A robot publishes odometry faster than its scan (the TurtleBot3: ~30 Hz and 5 Hz); ros_world publishes both with
one stamp per control step. A scan pairs with the latest odometry within half a control period of its stamp,
whichever of the two arrives second; each scan pairs once, and a scan less than `min_gap` after the last paired one
is skipped (a 10 Hz scanner drives the 5 Hz policy at its rate).
"""

from __future__ import annotations

from typing import Any


class Pairer:
    """Feed scans and odometry as they arrive; `scan` and `odom` return a (scan, odom, stamp) pair when one is due."""

    def __init__(self, control_dt: float):
        self.tolerance = 0.5 * control_dt
        self.min_gap = 0.75 * control_dt  # stamps of consecutive control steps are control_dt apart
        self.pending: tuple[float, Any] | None = None  # the newest scan not yet paired
        self.odom: tuple[float, Any] | None = None  # the newest odometry
        self.last: float | None = None  # stamp of the last paired scan

    def scan(self, stamp: float, data: Any) -> tuple[Any, Any, float] | None:
        if self.last is not None and stamp - self.last < self.min_gap and stamp >= self.last:
            return None  # the same step again (a lockstep world's republish), or sooner than one period
        self.pending = (stamp, data)
        return self._pair()

    def odometry(self, stamp: float, data: Any) -> tuple[Any, Any, float] | None:
        self.odom = (stamp, data)
        return self._pair()

    def _pair(self) -> tuple[Any, Any, float] | None:
        if self.pending is None or self.odom is None or abs(self.odom[0] - self.pending[0]) > self.tolerance:
            return None
        (stamp, scan), self.pending = self.pending, None
        self.last = stamp
        return scan, self.odom[1], stamp
