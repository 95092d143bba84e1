"""One env as a gymnasium.Env, for Stable-Baselines3 / CleanRL users: `gymnasium.make("lyapnav/TurtleBot3Stage2-v0")`."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from omegaconf import DictConfig

import envs
from envs.config import load_env_cfg


class TurtleBot3NavEnv(gymnasium.Env):
    """A single env on either engine. `terminated` on collision (or a reached goal when goals do not
    respawn), `truncated` at the 500-step timeout, as the VecEnv's `time_outs` says."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        cfg: DictConfig | dict[str, Any] | None = None,
        env: str = "turtlebot3_stage2",
        reward: str = "progress",
        backend: str = "batched",
    ):
        self.vec = envs.make(cfg if cfg is not None else load_env_cfg(env, reward), 1, backend)
        # bounds: ranges [0, range_max], heading [-pi, pi], distance up to the arena's diagonal
        # (then, with obstacle_info, min range and its bearing)
        v, diag = self.vec, 2 * np.sqrt(2) * self.vec.world.half
        high = np.array([v.range_max] * v.beams + [np.pi, diag] + [v.range_max, np.pi] * v.obstacle_info, np.float32)
        low = np.array([0.0] * v.beams + [-np.pi, 0.0] + [0.0, -np.pi] * v.obstacle_info, np.float32)
        self.observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.vec.gen.manual_seed(seed)
        obs = self.vec.reset()["policy"][0].numpy().copy()
        return obs, {}

    def step(self, action):
        td, reward, done, extras = self.vec.step(torch.as_tensor(np.asarray(action), dtype=torch.float32)[None])
        truncated = bool(extras["time_outs"][0])
        terminated = bool(done[0]) and not truncated
        # gymnasium wants the last observation of an ending episode; the VecEnv has already reset
        obs = extras["terminal_obs"][0].numpy().copy()
        info = {"goal_reached": bool(extras["goal_reached"][0]), "collision": bool(extras["collision"][0])}
        return obs, float(reward[0]), terminated, truncated, info
