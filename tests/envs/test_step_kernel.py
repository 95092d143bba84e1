"""The compiled step (envs/step_kernel.py): eager's episodes to float32 rounding on every kind of world (static,
moving obstacles, random layouts, LiDAR noise), the same generator stream, one build per world and size (a second
env loads it and steps bit for bit like the first), nothing written on a refused action, handed-out tensors never
rewritten, and one sentence for what cannot be compiled or loaded safely."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch

import envs
from envs.config import ConfigError
from envs.nav_env import NaNActionError
from envs.step_kernel import compile_step


@pytest.fixture(scope="session")
def cache_root(tmp_path_factory):
    """One kernel cache for the session: each world and size is compiled once (~12 s), then loaded."""
    return tmp_path_factory.mktemp("lyapnav-cache")


def kernels(root):
    return root / "step_kernels"


def steer(obs: torch.Tensor, g: torch.Generator, beams: int) -> torch.Tensor:
    """Random speed, a turn toward the goal plus noise: goals, collisions and timeouts all happen."""
    u = torch.rand(len(obs), 2, generator=g) * 2 - 1
    return torch.stack((u[:, 0], (obs[:, beams] / torch.pi + 0.5 * u[:, 1]).clamp(-1, 1)), 1)


def world(name: str, noise: float, steps: int):
    cfg = envs.load_env_cfg(name)
    cfg.lidar.noise_std = noise
    cfg.max_episode_steps = steps
    return cfg


@pytest.mark.parametrize("name, n, noise", [("turtlebot3_stage2", 1, 0.0), ("turtlebot3_stage4", 2, 0.01),
                                            ("randomized", 2, 0.0)])
def test_compiled_step_gives_eagers_episodes(cache_root, name, n, noise):
    cfg = world(name, noise, 60)
    eager, fast = envs.make(cfg, n, seed=5), envs.make(cfg, n, seed=5)
    compile_step(fast, kernels(cache_root))
    g = torch.Generator().manual_seed(0)
    worst, ended = 0.0, 0
    with torch.inference_mode():
        obs_e, obs_c = eager.reset()["policy"], fast.reset()["policy"]
        for t in range(240):
            a = steer(obs_e, g, eager.beams)
            td_e, r_e, d_e, x_e = eager.step(a)
            td_c, r_c, d_c, x_c = fast.step(a)
            # every end, goal and collision the same step; the numbers to float32 rounding (inductor fuses and
            # reorders the math: not bit for bit)
            for k in ("time_outs", "goal_reached", "collision"):
                assert torch.equal(x_e[k], x_c[k]), (t, k)
            assert torch.equal(d_e, d_c), t
            obs_e, obs_c = td_e["policy"], td_c["policy"]
            worst = max(worst, float((obs_e - obs_c).abs().max()), float((x_e["terminal_obs"] -
                                                                          x_c["terminal_obs"]).abs().max()))
            torch.testing.assert_close(r_c, r_e, atol=2e-3, rtol=0)
            assert ("episode" in x_e) == ("episode" in x_c)
            if "episode" in x_e:
                ended += len(x_e["episode"]["return"])
                assert torch.equal(x_e["episode"]["length"], x_c["episode"]["length"])
                torch.testing.assert_close(x_c["episode"]["return"], x_e["episode"]["return"], atol=2e-2, rtol=0)
            assert x_e["log"].keys() == x_c["log"].keys()
    assert worst < 1e-3 and ended >= 3
    # the same draws from the one generator: noise every step, goals and spawns at resets
    assert torch.equal(eager.gen.get_state(), fast.gen.get_state())


def test_a_second_env_loads_the_built_kernel_and_steps_bit_for_bit(cache_root):
    cfg = world("turtlebot3_stage2", 0.0, 60)
    a, b = envs.make(cfg, 1, seed=1), envs.make(cfg, 1, seed=1)
    ka, kb = compile_step(a, kernels(cache_root)), compile_step(b, kernels(cache_root))
    assert not kb.built and kb.path == ka.path and kb.path.is_file()
    assert not list(kernels(cache_root).glob(".staging-*"))  # built in a scratch folder, renamed whole
    g = torch.Generator().manual_seed(2)
    with torch.inference_mode():
        oa, ob = a.reset()["policy"], b.reset()["policy"]
        for _ in range(100):
            act = steer(oa, g, a.beams)
            oa, ob = a.step(act)[0]["policy"], b.step(act)[0]["policy"]
            assert torch.equal(oa, ob)


def test_a_refused_action_writes_nothing_and_handed_out_tensors_stay(cache_root):
    env = envs.make(world("turtlebot3_stage2", 0.0, 60), 1, seed=3)
    compile_step(env, kernels(cache_root))
    with torch.inference_mode():
        env.reset()
        for _ in range(5):
            obs, *_ = env.step(torch.tensor([[0.5, 0.1]]))
        before = env.state()
        with pytest.raises(NaNActionError, match="NaN or infinity"):
            env.step(torch.tensor([[float("nan"), 0.0]]))
        with pytest.raises(NaNActionError):
            env.step(torch.tensor([[0.0, float("inf")]]))
        after = env.state()
        assert all(torch.equal(before[k], after[k]) for k in env.PER_ENV)
        assert torch.equal(before["gen"], after["gen"])
        # a step's outputs are new tensors: the next steps never write into the ones handed out
        held = obs["policy"]
        kept = held.clone()
        for _ in range(30):
            env.step(torch.tensor([[1.0, 0.0]]))  # into the wall: a collision and a reset among them
        assert torch.equal(held, kept)


def test_gymnasium_make_compile_runs_the_eager_episodes(cache_root, monkeypatch):
    monkeypatch.setenv("LYAPNAV_CACHE", str(cache_root))  # the session's N = 1 stage-2 kernel, loaded
    eager = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", cfg=world("turtlebot3_stage2", 0.0, 60))
    fast = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", cfg=world("turtlebot3_stage2", 0.0, 60), compile=True)
    rng = np.random.default_rng(0)
    oe, _ = eager.reset(seed=4)
    oc, _ = fast.reset(seed=4)
    ends = 0
    for _ in range(200):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        oe, re, te, tre, ie = eager.step(a)
        oc, rc, tc, trc, ic = fast.step(a)
        assert (te, tre, ie) == (tc, trc, ic)
        np.testing.assert_allclose(oc, oe, atol=1e-3, rtol=0)
        assert abs(rc - re) < 2e-3
        if te or tre:
            ends += 1
            oe, _ = eager.reset()
            oc, _ = fast.reset()
            np.testing.assert_allclose(oc, oe, atol=1e-3, rtol=0)
    assert ends >= 2


def test_what_cannot_be_compiled_or_loaded_safely_is_one_sentence(tmp_path, env_cfg):
    with pytest.raises(ConfigError, match=r"^compile = 'yes' is invalid: must be true or false\.$"):
        envs.make(env_cfg, 1, compile="yes")
    with pytest.raises(ConfigError, match=r"^backend = 'pybullet' is invalid: must be batched to compile the step"):
        envs.make(env_cfg, 1, "pybullet", compile=True)
    # a cache others can write could hold their code, which loading a package would run
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    env = envs.make(env_cfg, 1)
    with pytest.raises(ConfigError, match=r"^step kernel cache = '.*shared' is invalid: must be owned by this user "
                                          r"and writable by nobody else"):
        compile_step(env, shared)
    assert list(shared.iterdir()) == []  # refused before anything is traced or built
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    with pytest.raises(ConfigError, match=r"^step kernel cache = '.*a-file/k' is invalid: it cannot be created"):
        compile_step(env, blocked / "k")
    assert env._advance == env.advance  # the env steps eagerly as before
