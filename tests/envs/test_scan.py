"""The robot's sensors as the task's inputs (envs/scan.py) and the one observation and action (envs/observation.py):
hand-computed cases, and scans synthesised from the engine's own ray caster giving the env's observation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import envs
from envs.config import ConfigError
from envs.observation import Task, action_of, beam_angles, velocity
from envs.scan import ScanShape, beam_samples, convert_ranges, quaternion_of, yaw_of
from tests.conftest import make_env

LDS01 = ScanShape(0.0, math.radians(1.0), 360)  # hls_lfcd_lds_driver: 360 samples from 0 at 1 degree
GAZEBO24 = ScanShape(0.0, 6.28319 / 23, 24)  # turtlebot3_burger.gazebo.xacro: 24 samples over [0, 6.28319]


def test_nearest_sample_per_beam_any_start_step_and_direction():
    uniform = beam_angles(24, "uniform").double().numpy()
    # the LDS-01: beam k (15 k degrees) is sample 15 k exactly
    assert beam_samples(LDS01, uniform).tolist() == [15 * k for k in range(24)]
    # a scan from -180 degrees at 1 degree: beam k at 15 k degrees is sample 180 + 15 k (mod 360)
    assert beam_samples(ScanShape(-math.pi, math.radians(1), 360), uniform).tolist() == \
        [(180 + 15 * k) % 360 for k in range(24)]
    # clockwise (negative increment) from 0: 15 k degrees counter-clockwise is -(360 - 15 k), sample (360 - 15 k) % 360
    assert beam_samples(ScanShape(0.0, -math.radians(1), 360), uniform).tolist() == \
        [(360 - 15 * k) % 360 for k in range(24)]
    # 720 samples at 0.5 degree from 0.25 degree: 15 k lies between 30 k - 1 and 30 k (0.25 away): the nearer of
    # the two samples 0.25 deg either side is the first (argmin's first of equal gaps) or the one at 0.25 below
    idx = beam_samples(ScanShape(math.radians(0.25), math.radians(0.5), 720), uniform)
    assert all(abs((0.25 + 0.5 * i) - 15 * k) <= 0.25 + 1e-9 or abs((0.25 + 0.5 * i) - 15 * k - 360) <= 0.25 + 1e-9
               for k, i in enumerate(idx))
    # Gazebo's 24 spread onto the gazebo layout: sample k is beam k (beam 23 on beam 0 at 2 pi: either sample)
    gz = beam_samples(GAZEBO24, beam_angles(24, "gazebo").double().numpy())
    assert gz[:23].tolist() == list(range(23)) and gz[23] in (0, 23)


def test_a_scan_that_cannot_give_the_beams_is_refused_in_one_sentence():
    uniform = beam_angles(24, "uniform").double().numpy()
    half = ScanShape(-math.pi / 2, math.radians(1), 181)  # 180 degrees, front only
    with pytest.raises(ConfigError) as err:
        beam_samples(half, uniform, "scan")
    msg = str(err.value)
    assert msg.startswith("topic 'scan' is invalid: its scan covers 181 samples from -90.0 to 90.0 deg")
    assert "beam 7 at 105.0 deg is 15.0 deg from the nearest" in msg and msg.count(".") >= 1
    with pytest.raises(ConfigError, match="0 samples"):
        beam_samples(ScanShape(0.0, 0.1, 0), uniform)
    with pytest.raises(ConfigError, match="angle_increment 0.0"):
        beam_samples(ScanShape(0.0, 0.0, 360), uniform)
    # 270 degrees (from -135, as many 2-D LiDARs): the beams behind, 150 to 210 deg, have no sample
    with pytest.raises(ConfigError, match="beam 10 at 150.0 deg is 15.0 deg from the nearest"):
        beam_samples(ScanShape(-math.radians(135), math.radians(1), 271), uniform)


def test_invalid_returns_inf_and_nan_by_rule():
    index = np.arange(6)
    raw = np.array([0.0, np.inf, -np.inf, np.nan, 0.05, 5.0])
    # LDS-01 default: 0.0 and NaN are no return (3.5); +inf no return; -inf too close; 0.05 clamps to 0.12
    assert convert_ranges(raw, index, 0.12, 3.5).tolist() == pytest.approx([3.5, 3.5, 0.12, 3.5, 0.12, 3.5])
    # range_min: 0.0 and NaN read as an obstacle at range_min (ROBOTIS's NaN -> 0, then clipped)
    assert convert_ranges(raw, index, 0.12, 3.5, "range_min").tolist() == \
        pytest.approx([0.12, 3.5, 0.12, 0.12, 0.12, 3.5])
    assert convert_ranges(raw, index, 0.12, 3.5).dtype == np.float32
    with pytest.raises(ConfigError, match="drive.scan.invalid_return = 'zero' is invalid: must be one of range_max"):
        convert_ranges(raw, index, 0.12, 3.5, "zero")


def test_yaw_from_quaternion_hand_computed():
    for yaw in (0.0, 0.3, -2.0, math.pi - 1e-6, 1.5):
        assert yaw_of(*quaternion_of(yaw)) == pytest.approx(yaw, abs=1e-12)
    # 90 degrees about z: (0, 0, sin 45, cos 45)
    assert yaw_of(0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)) == pytest.approx(math.pi / 2)
    # roll 0.2 about x, then yaw 0.7 about z (pitch 0): q = (sr cy, sr sy, cr sy, cr cy) in half angles; the yaw
    # stays 0.7
    cr, sr, cy, sy = math.cos(0.1), math.sin(0.1), math.cos(0.35), math.sin(0.35)
    assert yaw_of(sr * cy, sr * sy, cr * sy, cr * cy) == pytest.approx(0.7, abs=1e-12)


def test_action_map_and_its_inverse_hand_computed():
    a = torch.tensor([[-1.0, 0.0], [1.0, 1.0], [0.0, -0.5], [3.0, -7.0]])
    v, w = velocity(a, 0.0, 0.22, 2.84)
    assert v.tolist() == pytest.approx([0.0, 0.22, 0.11, 0.22]) and w.tolist() == pytest.approx([0, 2.84, -1.42, -2.84])
    # the inverse on the range; a command past the limits reads as the limit
    back = action_of(torch.tensor([0.0, 0.22, 0.11, 0.5]), torch.tensor([0.0, 2.84, -1.42, -9.0]), 0.0, 0.22, 2.84)
    assert back.flatten().tolist() == pytest.approx([-1.0, 0.0, 1.0, 1.0, 0.0, -0.5, 1.0, -1.0])


def _episode_poses(env_cfg, layout: str, n: int = 8, steps: int = 12):
    """(env, poses [M, 3], goals [M, 2], observations [M, obs]) along episodes from evaluate's random starts."""
    from pipeline.evaluate import draw_episodes

    cfg = env_cfg.copy()
    cfg.lidar.layout = layout
    env, starts, goals = draw_episodes(cfg, n, 300000, "batched", random_start=True)
    obs = env.reset_to(starts, goals)["policy"]
    gen = torch.Generator().manual_seed(0)
    poses, gs, out = [env.pose.clone()], [env.goal.clone()], [obs.clone()]
    for _ in range(steps):
        env.step(torch.rand(n, 2, generator=gen) * 2 - 1)
        poses.append(env.pose.clone()), gs.append(env.goal.clone()), out.append(env.obs.clone())
    return env, torch.cat(poses), torch.cat(gs), torch.cat(out)


@pytest.mark.parametrize("scanner, layout, no_return", [("lds01", "uniform", 0.0), ("gazebo24", "gazebo", math.inf)])
def test_synthesised_scans_give_the_envs_own_observation(env_cfg, scanner, layout, no_return):
    """The LDS-01's 360 samples (0.0 past range) and Gazebo's 24-sample spread (inf past range), cast by the engine's
    caster at poses along evaluate's episodes, convert to the env's observation there."""
    shape = LDS01 if scanner == "lds01" else GAZEBO24
    env, poses, goals, want = _episode_poses(env_cfg, layout)
    task = Task.from_cfg(env.cfg)
    samples = shape.angle_min + torch.arange(shape.count, dtype=torch.float64) * shape.angle_increment
    scans = env.caster.cast(env.lidar_origins(poses), poses[:, 2:3] + samples.float())
    scans = torch.where(scans >= task.range_max, no_return, scans).numpy()  # what the scanner reports past range
    index = beam_samples(shape, task.beam_angles.double().numpy())
    ranges = torch.as_tensor(np.stack([convert_ranges(s, index, task.range_min, task.range_max) for s in scans]))
    got = task.observation(ranges, poses, goals)
    assert got.shape == want.shape and (want[:, :24] < task.range_max).any()  # some beams see an obstacle
    torch.testing.assert_close(got, want, atol=1e-4, rtol=0)


def test_the_env_calls_the_shared_functions(env_cfg):
    """NavVecEnv's observation is Task.observation of its own ranges, pose and goal (obstacle_info too)."""
    for info in (False, True):
        env = make_env(env_cfg, 3, **{"observation.obstacle_info": info})
        env.reset()
        env.step(torch.tensor([[0.5, 0.2], [1.0, -0.4], [-1.0, 1.0]]))
        task = Task.from_cfg(env.cfg)
        assert torch.equal(task.observation(env.ranges, env.pose, env.goal), env.obs)
        assert env.obs.shape[1] == envs.observation_size(env.cfg) == 26 + 2 * info
