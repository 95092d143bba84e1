"""A robot's sensors as the task's inputs, in pure numpy: a LaserScan's ranges -> the beams of env.lidar.layout, an
Odometry's pose -> (x, y, yaw). The ROS 2 node (pipeline/drive.py) only unpacks messages into these.

Scanners differ in what they publish (REP 117 leaves a missing return to the driver):
- the real LDS-01 (hls_lfcd_lds_driver, hlds_laser_publisher.cpp): 360 samples from angle_min 0 at 1 degree, a
  missing return as 0.0;
- Gazebo's ray sensor (turtlebot3_burger.gazebo.xacro): 24 or 360 samples spread over [0, 2 pi] inclusive, a
  missing return as +inf (ROBOTIS's humble/jazzy dqn_environment.py reads inf as 3.5 and NaN as 0).
Each beam takes the sample nearest its angle, for any angle_min, angle_increment and count; a scan with no sample
within half an increment of some beam (one covering 180 degrees only) is refused, in one sentence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from envs.config import ConfigError, choose

INVALID_RETURN = {"range_max": "no return (the LDS-01's meaning of 0.0)", "range_min": "an obstacle at range_min"}
"""drive.scan.invalid_return: what a 0.0, negative or NaN sample reads as. +inf is always no return (range_max) and
-inf always too close (range_min), as REP 117 defines them."""


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + math.pi, 2 * math.pi) - math.pi


@dataclass(frozen=True)
class ScanShape:
    """What a scan covers: its first angle, signed step (rad) and sample count."""

    angle_min: float
    angle_increment: float
    count: int

    def describe(self) -> str:
        last = self.angle_min + (self.count - 1) * self.angle_increment
        return (f"{self.count} samples from {math.degrees(self.angle_min):.1f} to {math.degrees(last):.1f} deg "
                f"at {math.degrees(self.angle_increment):.3g} deg")


def beam_samples(shape: ScanShape, beams: np.ndarray, topic: str = "scan") -> np.ndarray:
    """The index of the sample nearest each beam angle (rad from the heading, counter-clockwise). [beams] int

    Raises:
        ConfigError: One sentence naming `topic`, what the scan covers and what the beams need, if a beam has no
            sample within half an increment of its angle (or the scan has no samples).
    """
    step = abs(shape.angle_increment)
    if shape.count < 1 or not math.isfinite(shape.angle_min) or not math.isfinite(step) or step == 0:
        raise ConfigError(f"topic {topic!r} is invalid: its scan has {shape.count} samples at angle_increment "
                          f"{shape.angle_increment!r}; the policy needs a scan round the robot.")
    angles = shape.angle_min + np.arange(shape.count) * shape.angle_increment
    diff = np.abs(_wrap(angles[None, :] - np.asarray(beams, dtype=np.float64)[:, None]))  # [beams, count]
    index = diff.argmin(1)
    gap = diff[np.arange(len(index)), index]
    # half a step (and a hair: a beam exactly between two samples, as Gazebo's 24 spread gives 180 degrees)
    far = np.nonzero(gap > step / 2 * (1 + 1e-6) + 1e-9)[0]
    if len(far):
        k = int(far[0])
        raise ConfigError(
            f"topic {topic!r} is invalid: its scan covers {shape.describe()}, but the policy's {len(beams)} beams "
            f"(env.lidar.layout) need a sample within half a step of each, and beam {k} at "
            f"{math.degrees(float(beams[k])):.1f} deg is {math.degrees(float(gap[k])):.1f} deg from the nearest; "
            "publish a scan round the robot (360 degrees).")
    return index


def convert_ranges(ranges: np.ndarray, index: np.ndarray, range_min: float, range_max: float,
                   invalid_return: str = "range_max") -> np.ndarray:
    """A scan's ranges [count] -> the beams' raw ranges [beams] (float32, in [range_min, range_max]).

    +inf reads as range_max (no return), -inf as range_min (too close), and 0.0, negative or NaN as
    `invalid_return` (range_max: no return, the LDS-01's 0.0; range_min: an obstacle there).
    """
    choose(INVALID_RETURN, "drive.scan.invalid_return", invalid_return)
    r = np.asarray(ranges, dtype=np.float64)[index]
    bad = np.isnan(r) | ((r <= 0) & ~np.isneginf(r))
    r = np.where(bad, range_max if invalid_return == "range_max" else range_min, r)
    # +inf clips to range_max, -inf (and anything too close) to range_min: the env's own clip
    return np.clip(r, range_min, range_max).astype(np.float32)


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw (rad, about z) of a unit quaternion: atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_of(yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation by `yaw` about z."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)
