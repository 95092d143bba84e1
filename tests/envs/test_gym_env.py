"""The gymnasium wrapper: registered id, spaces, the env checker, and an episode that ends."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401  (registers lyapnav/TurtleBot3Stage2-v0)


def test_registered_env_passes_gymnasium_checker():
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (26,) and obs.dtype == np.float32
    assert env.action_space.shape == (2,)


def test_episode_terminates_on_collision_with_terminal_obs():
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", backend="pybullet")
    env.reset(seed=0)
    # drive straight ahead from the origin: the wall at x = 1.85 stops it after ~(1.85 - 0.13) / 0.044 steps
    for t in range(100):
        obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["collision"]
    assert t == 39  # 1.72 m at 0.044 m per step: the 40th step brings the wall under 0.13 m
    assert obs[0] < 0.13 and reward < -100
