"""One env as a gymnasium.Env, for Stable-Baselines3 / CleanRL users: `gymnasium.make("lyapnav/TurtleBot3Stage2-v0")`.

It steps the scalar core (envs/single.py: the vectorised env's numbers for N = 1 without torch in the step);
a config that core does not cover runs on `envs.make(cfg, 1, backend)` instead, with the same results.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from omegaconf import DictConfig

import envs
from envs import single
from envs.config import load_env_cfg


class _VecCore:
    """`envs.make(cfg, 1, backend)` behind SingleNavEnv's reset / step; other attributes are the VecEnv's."""

    def __init__(self, vec: envs.NavVecEnv):
        self.vec = vec

    def __getattr__(self, name: str) -> Any:
        if name == "vec":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.vec, name)

    def reset(self) -> np.ndarray:
        return self.vec.reset()["policy"][0].numpy().copy()

    def step(self, action) -> single.Step:
        td, reward, done, extras = self.vec.step(torch.as_tensor(np.asarray(action), dtype=torch.float32)[None])
        return single.Step(
            td["policy"][0].numpy().copy(), reward[0].numpy(), bool(done[0]), bool(extras["time_outs"][0]),
            bool(extras["goal_reached"][0]), bool(extras["collision"][0]),
            extras["terminal_obs"][0].numpy().copy(), tuple(extras["terminal_pose"][0].numpy()), None,
        )

    def close(self) -> None:
        if hasattr(self.vec, "close"):
            self.vec.close()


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
        cfg = cfg if cfg is not None else load_env_cfg(env, reward)
        #: why the vectorised env runs this config (None: the scalar core does)
        self.fallback_reason: str | None = None
        try:
            self.core: single.SingleNavEnv | _VecCore = single.make(cfg, backend)
        except single.Unsupported as why:
            self.core, self.fallback_reason = _VecCore(envs.make(cfg, 1, backend)), str(why)
        # bounds: ranges [0, range_max], heading [-pi, pi], distance up to the arena's diagonal
        # (then, with obstacle_info, min range and its bearing)
        c, diag = self.core, 2 * np.sqrt(2) * self.core.world.half
        high = np.array([c.range_max] * c.beams + [np.pi, diag] + [c.range_max, np.pi] * c.obstacle_info, np.float32)
        low = np.array([0.0] * c.beams + [-np.pi, 0.0] + [0.0, -np.pi] * c.obstacle_info, np.float32)
        self.observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.gen.manual_seed(seed)
        return self.core.reset(), {}

    def step(self, action):
        s = self.core.step(action)
        # gymnasium wants the last observation of an ending episode (the core has already reset); on a step
        # where the goal respawns, the observation of the new goal, which the next action is chosen from
        obs = s.terminal_obs if s.done else s.obs
        info = {"goal_reached": s.goal_reached, "collision": s.collision}
        return obs, float(s.reward), s.done and not s.time_out, s.time_out, info

    def close(self) -> None:
        self.core.close()
