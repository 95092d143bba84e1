"""Hand-computed LiDAR readings at chosen poses, on both engines, and the engines agreeing beam by beam."""

from __future__ import annotations

import math

import pytest
import torch

import envs
from tests.conftest import make_env

BACKENDS = ["batched", "pybullet"]
HALF = 1.85  # interior half side (3.7 m / 2)
R = 0.15  # cylinder radius, centres at (+-0.6, +-0.6)


def ranges_at(env_cfg, backend, pose, goal=(1.0, -1.0), **overrides):
    env = make_env(env_cfg, 1, backend, **overrides)
    obs = env.reset_to(torch.tensor([pose]), torch.tensor([goal]))["policy"][0]
    return obs[:24], obs[24:]


@pytest.mark.parametrize("backend", BACKENDS)
def test_origin_facing_x(env_cfg, backend):
    r, _ = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0))
    # beam 0 straight ahead to the wall face at x = 1.85
    assert r[0] == pytest.approx(HALF, abs=2e-3)
    # beam 3 at 45 deg: straight at the cylinder centre (0.6, 0.6), 0.6*sqrt(2) away, minus its radius
    assert r[3] == pytest.approx(0.6 * math.sqrt(2) - R, abs=2e-3)
    # beam 1 at 15 deg passes the cylinder (its centre is 0.6*sqrt(2)*sin(30 deg) = 0.42 m off the beam)
    assert r[1] == pytest.approx(HALF / math.cos(math.radians(15)), abs=2e-3)
    # beam 6 at 90 deg (counter-clockwise: +y) to the wall y = 1.85; beams 9, 15, 21 at the other cylinders
    assert r[6] == pytest.approx(HALF, abs=2e-3)
    for k in (9, 15, 21):
        assert r[k] == pytest.approx(0.6 * math.sqrt(2) - R, abs=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gazebo_layout_spreads_the_beams_over_two_pi_inclusive(backend):
    # Gazebo Classic: angle_k = min + k (max - min) / (samples - 1), 24 samples over 0 -> 2 pi: step 2 pi / 23.
    # In the empty arena (stage 1) from the centre, beam k at angle a < 45 deg reads the wall x = 1.85 at 1.85 / cos a
    cfg = envs.load_env_cfg("turtlebot3_stage1")
    step = 2 * math.pi / 23
    r, _ = ranges_at(cfg, backend, (0.0, 0.0, 0.0), **{"lidar.layout": "gazebo"})
    assert r[1] == pytest.approx(HALF / math.cos(step), abs=2e-3)  # 1.9214 m; uniform's 15 deg reads 1.9153
    assert r[2] == pytest.approx(HALF / math.cos(2 * step), abs=2e-3)
    assert r[6] == pytest.approx(HALF / math.sin(6 * step), abs=2e-3)  # 93.9 deg: the wall y = 1.85
    assert r[0] == pytest.approx(HALF, abs=2e-3) and r[23] == pytest.approx(HALF, abs=2e-3)  # beam 23 on beam 0
    u, _ = ranges_at(cfg, backend, (0.0, 0.0, 0.0), **{"lidar.layout": "uniform"})
    assert u[1] == pytest.approx(HALF / math.cos(math.radians(15)), abs=2e-3)
    assert u[23] == pytest.approx(HALF / math.cos(math.radians(15)), abs=2e-3)  # -15 deg


@pytest.mark.parametrize("backend", BACKENDS)
def test_rotated_pose_and_goal_terms(env_cfg, backend):
    # at (1.0, 0.0) facing +y (yaw = 90 deg): beam 0 reads the wall y = 1.85; beam 18 points at
    # 90 + 18 * 15 = 360 deg, i.e. +x, and reads the wall x = 1.85 at 0.85 m
    r, tail = ranges_at(env_cfg, backend, (1.0, 0.0, math.pi / 2), goal=(1.0, -1.0))
    assert r[0] == pytest.approx(HALF, abs=2e-3)
    assert r[18] == pytest.approx(HALF - 1.0, abs=2e-3)
    # beam 12 (facing -y) from (1, 0) to the wall y = -1.85
    assert r[12] == pytest.approx(HALF, abs=2e-3)
    # goal straight behind: heading +-pi, distance 1
    assert abs(float(tail[0])) == pytest.approx(math.pi, abs=1e-5)
    assert float(tail[1]) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_range_limits_and_mount_offset(env_cfg, backend):
    # 0.05 m from the cylinder surface at (0.6, 0.6): the reading clamps to range_min = 0.12
    r, _ = ranges_at(env_cfg, backend, (0.6 - R - 0.05, 0.6, 0.0))
    assert r[0] == pytest.approx(0.12, abs=1e-6)
    # the Burger's LiDAR 0.032 m behind the centre: the forward beam from the origin reads 1.882
    r, _ = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0), **{"lidar.mount_offset": -0.032})
    assert r[0] == pytest.approx(HALF + 0.032, abs=2e-3)
    # a longer range than the arena is never returned: range_max 1.0 clips the 1.85 m wall
    r, _ = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0), **{"lidar.range_max": 1.0})
    assert r[0] == pytest.approx(1.0, abs=1e-6)
    assert r[3] == pytest.approx(0.6 * math.sqrt(2) - R, abs=2e-3)


def test_noise_is_seeded(env_cfg):
    kw = {"lidar.noise_std": 0.01}
    pose, goal = torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[1.0, 1.0]])
    a = make_env(env_cfg, 1, seed=3, **kw).reset_to(pose, goal)["policy"]
    b = make_env(env_cfg, 1, seed=3, **kw).reset_to(pose, goal)["policy"]
    clean = make_env(env_cfg, 1, seed=3).reset_to(pose, goal)["policy"]
    assert torch.equal(a, b)
    noise = (a - clean)[0, :24]
    assert 0.002 < noise.std() < 0.03


def _grazing(pose: torch.Tensor, cylinders, beams=24, margin=0.01) -> torch.Tensor:
    """Beams that pass within `margin` of a cylinder's edge: pybullet may flip hit/miss there."""
    ang = pose[:, 2:3] + torch.arange(beams) * (2 * math.pi / beams)
    ux, uy = torch.cos(ang), torch.sin(ang)
    mask = torch.zeros_like(ang, dtype=torch.bool)
    for cx, cy in cylinders:
        fx, fy = cx - pose[:, 0:1], cy - pose[:, 1:2]
        along = fx * ux + fy * uy
        perp = (fx * uy - fy * ux).abs()
        mask |= (along > 0) & ((perp - R).abs() < margin)
    return mask


def test_engines_agree_on_random_poses(env_cfg):
    n = 600
    gen = torch.Generator().manual_seed(7)
    cyl = [(0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6)]
    # free poses: inside the walls by the robot radius, centre outside every cylinder by 2 cm
    xy = (torch.rand(4 * n, 2, generator=gen) * 2 - 1) * (HALF - 0.105)
    free = torch.stack([torch.hypot(xy[:, 0] - cx, xy[:, 1] - cy) > R + 0.02 for cx, cy in cyl]).all(0)
    xy = xy[free][:n]
    yaw = (torch.rand(n, 1, generator=gen) * 2 - 1) * math.pi
    pose = torch.cat([xy, yaw], 1)
    goals = torch.zeros(n, 2)
    ranges = {}
    for backend in BACKENDS:
        env = make_env(env_cfg, n, backend)
        ranges[backend] = env.reset_to(pose, goals)["policy"][:, :24]
    keep = ~_grazing(pose, cyl)
    diff = (ranges["batched"] - ranges["pybullet"]).abs()[keep]
    assert keep.float().mean() > 0.95  # the comparison covers almost every beam
    assert diff.numel() >= 500 * 22
    assert diff.max() < 5e-3, f"engines differ by {diff.max():.4f} m"


def test_stage1_has_no_obstacles():
    import envs

    env = envs.make(envs.load_env_cfg("turtlebot3_stage1"), 1)
    r = env.reset_to(torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[1.0, 1.0]]))["policy"][0, :24]
    # beam k at 15k deg reaches the square's boundary at 1.85 / max(|cos|, |sin|)
    ang = torch.arange(24) * (2 * math.pi / 24)
    expected = HALF / torch.maximum(torch.cos(ang).abs(), torch.sin(ang).abs())
    assert torch.allclose(r, expected, atol=1e-4)
