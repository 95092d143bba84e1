"""The scalar single env (envs/single.py) against the vectorised env at N = 1, side by side from one seed:
the same observations, rewards, dones, terminal observations and goal respawns over long runs."""

from __future__ import annotations

import dataclasses
import math

import gymnasium
import numpy as np
import pytest
import torch

import envs
from envs import single
from envs.gym_env import TurtleBot3NavEnv, _VecCore
from tests.conftest import make_env

# bit for bit where envs.single finds the routines torch calls (MKL VML, libm); float32 rounding elsewhere
ATOL = 0.0 if single.MATCHES_TORCH else 1e-5


def _action(obs: np.ndarray, rng: np.random.Generator, beams: int) -> np.ndarray:
    # random speed, a turn toward the goal plus noise: collisions, goals and timeouts all happen
    u = rng.uniform(-1, 1, 2)
    return np.array([u[0], np.clip(obs[beams] / math.pi + 0.5 * u[1], -1, 1)], np.float32)


def side_by_side(cfg, backend: str, steps: int, seed: int = 0, **overrides) -> dict[str, int]:
    """Step envs.make(cfg, 1, backend) and the scalar env with the same actions; assert they agree at every
    step; return the event counts."""
    vec = make_env(cfg, 1, backend, seed, **overrides)
    one = single.make(vec.world.cfg, backend, seed)  # the config with the overrides applied
    assert single.unsupported(one.world) is None
    obs = vec.reset()["policy"][0].numpy()
    np.testing.assert_allclose(one.reset(), obs, rtol=0, atol=ATOL)
    rng = np.random.default_rng(seed)
    counts = {"done": 0, "time_out": 0, "goal_reached": 0, "collision": 0}
    for t in range(steps):
        a = _action(obs, rng, one.beams)
        td, rew, done, extras = vec.step(torch.from_numpy(a)[None])
        s = one.step(a)
        events = {"done": bool(done[0]), "time_out": bool(extras["time_outs"][0]),
                  "goal_reached": bool(extras["goal_reached"][0]), "collision": bool(extras["collision"][0])}
        assert events == {k: getattr(s, k) for k in events}, f"step {t}"
        obs = td["policy"][0].numpy()
        np.testing.assert_allclose(s.obs, obs, rtol=0, atol=ATOL, err_msg=f"obs, step {t}")
        np.testing.assert_allclose(s.terminal_obs, extras["terminal_obs"][0].numpy(), rtol=0, atol=ATOL,
                                   err_msg=f"terminal_obs, step {t}")
        np.testing.assert_allclose(s.reward, rew[0].numpy(), rtol=0, atol=ATOL, err_msg=f"reward, step {t}")
        np.testing.assert_allclose(one.goal, vec.goal[0].numpy(), rtol=0, atol=0, err_msg=f"goal, step {t}")
        if s.episode is not None:
            assert s.episode["length"] == float(extras["episode"]["length"][0])
            ret = float(extras["episode"]["return"][0])
            assert s.episode["return"] == pytest.approx(ret, abs=max(ATOL, 1e-9))
        counts = {k: n + events[k] for k, n in counts.items()}
    one.close()
    if hasattr(vec, "close"):
        vec.close()
    return counts


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
@pytest.mark.parametrize("stage", ["turtlebot3_stage2", "turtlebot3_stage4"])
@pytest.mark.parametrize("random_spawn", [False, True])
def test_scalar_env_matches_vectorised(stage, backend, random_spawn):
    # stage 4: boxes and two moving cylinders; a short timeout so episodes also end by time
    counts = side_by_side(envs.load_env_cfg(stage), backend, 2000 if random_spawn else 600, seed=3,
                          **{"max_episode_steps": 80, "robot.randomize_spawn": random_spawn})
    assert min(counts.values()) >= 3, counts  # every kind of event happened, several times


def test_scalar_env_matches_vectorised_with_mesh_collision():
    # env.pybullet.collision = mesh: the scalar core's pybullet bodies come from the same URDFs and meshes
    counts = side_by_side(envs.load_env_cfg("turtlebot3_stage4"), "pybullet", 600, seed=3,
                          **{"max_episode_steps": 80, "pybullet.collision": "mesh"})
    assert min(counts.values()) >= 3, counts


def test_scalar_env_options_match_vectorised():
    # LiDAR noise (a torch.randn per step), mount offset, obstacle_info, ROBOTIS reward, rotating obstacles
    opts = {"max_episode_steps": 60, "robot.randomize_spawn": True, "lidar.noise_std": 0.01,
            "lidar.mount_offset": -0.032, "observation.obstacle_info": True}
    side_by_side(envs.load_env_cfg("turtlebot3_stage2", "robotis"), "batched", 600, seed=1, **opts)
    side_by_side(envs.load_env_cfg("turtlebot3_stage3"), "batched", 600, seed=2, **opts)
    # goals that end the episode instead of respawning
    counts = side_by_side(envs.load_env_cfg("turtlebot3_stage2"), "batched", 600, seed=4,
                          **{"goal.respawn_on_reach": False, "max_episode_steps": 60})
    assert counts["goal_reached"] >= 1


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
def test_reset_to_and_actions_as_the_vectorised_env(env_cfg, backend):
    vec, one = make_env(env_cfg, 1, backend), single.make(env_cfg, backend)
    pose, goal = [0.6 - 0.15 - 0.16, 0.6, 0.0], [-1.0, -1.0]
    o_vec = vec.reset_to(torch.tensor([pose]), torch.tensor([goal]), torch.tensor([7]))["policy"][0].numpy()
    np.testing.assert_allclose(one.reset_to(pose, goal, steps=7), o_vec, rtol=0, atol=ATOL)
    # clipped actions; the collision ends the episode and resets to the spawn with a sampled goal
    td, rew, done, extras = vec.step(torch.tensor([[5.0, 0.0]]))
    s = one.step([5.0, 0.0])
    assert s.done and s.collision and bool(done[0])
    np.testing.assert_allclose(s.obs, td["policy"][0].numpy(), rtol=0, atol=ATOL)
    np.testing.assert_allclose(one.pose, vec.pose[0].numpy(), rtol=0, atol=ATOL)
    with pytest.raises(envs.NaNActionError):
        one.step([float("nan"), 0.0])


def test_configs_the_scalar_env_does_not_cover_fall_back(env_cfg, monkeypatch):
    # a reward term with no scalar version: a clear error, and the gym wrapper runs the vectorised env
    monkeypatch.setitem(envs.rewards.TERMS, "speed", lambda s: s.distance * 0.0)
    cfg = envs.load_env_cfg()
    cfg.reward.terms.speed = {"fn": "speed", "weight": 1.0, "params": {}}
    with pytest.raises(single.Unsupported, match="env.reward.terms.speed.fn = 'speed'"):
        single.make(cfg)
    env = TurtleBot3NavEnv(cfg)
    assert isinstance(env.core, _VecCore) and "speed" in env.fallback_reason
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[0].shape == (26,)
    # per-episode layouts (env.layout.randomize) are the vectorised env's
    world = envs.World.from_cfg(env_cfg)
    randomized = dataclasses.replace(world, cfg={**world.cfg, "layout": {"randomize": True}})
    assert "env.layout.randomize" in single.unsupported(randomized)
    assert single.unsupported(world) is None


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
def test_gym_wrapper_steps_the_scalar_core_as_the_vectorised_one(backend):
    fast = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", backend=backend).unwrapped
    slow = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", backend=backend).unwrapped
    assert isinstance(fast.core, single.SingleNavEnv) and fast.fallback_reason is None
    slow.core = _VecCore(envs.make(envs.load_env_cfg(), 1, backend))
    a, b = fast.reset(seed=5)[0], slow.reset(seed=5)[0]
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(300):
        action = _action(a, rng, 24)
        out_a, out_b = fast.step(action), slow.step(action)
        (a, ra, ta, tra, ia), (b, rb, tb, trb, ib) = out_a, out_b
        np.testing.assert_allclose(a, b, rtol=0, atol=ATOL)
        assert (ta, tra, ia) == (tb, trb, ib) and ra == pytest.approx(rb, abs=max(ATOL, 1e-12))
        if ta or tra:
            ended += 1
            a, b = fast.reset()[0], slow.reset()[0]
    assert ended >= 2
    fast.close(), slow.close()


@pytest.mark.skipif(not single.MATCHES_TORCH, reason="no MKL VML / libm routines: float32 rounding only")
def test_float32_routines_are_torchs():
    x = torch.from_numpy(np.random.default_rng(0).uniform(-7, 7, 240).astype(np.float32))
    y = torch.from_numpy(np.random.default_rng(1).uniform(-3, 3, 240).astype(np.float32))
    vml = single._Vml((240,), "Cos", "Sin", "Sqrt")
    vml.x[...] = x.abs().numpy()
    cos, sin, sqrt = vml()
    assert np.array_equal(cos, torch.cos(x.abs()).numpy()) and np.array_equal(sin, torch.sin(x.abs()).numpy())
    assert np.array_equal(sqrt, torch.sqrt(x.abs()).numpy())
    for i in range(0, 240, 8):  # torch's scalar loop: tensors shorter than a vector register pair
        xs, ys = x[i:i + 8], y[i:i + 8]
        for fn, ref in ((single._atan2f, torch.atan2(ys, xs)), (single._hypotf, torch.hypot(xs, ys))):
            args = (ys, xs) if fn is single._atan2f else (xs, ys)
            assert [np.float32(fn(*map(float, p))) for p in zip(*args, strict=True)] == ref.tolist()
        assert [np.float32(single._powf(2.0, float(v))) for v in ys] == torch.pow(2.0, ys).tolist()
