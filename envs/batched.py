"""The batched engine: the world's geometry ray-cast analytically in torch for all envs at once."""

from __future__ import annotations

import torch

from envs.nav_env import NavVecEnv
from envs.raycast import AnalyticCaster
from envs.world import World


class BatchedNavEnv(NavVecEnv):
    """Same task as the pybullet engine; LiDAR by `AnalyticCaster` (a test holds the two equal)."""

    pure_lidar = True

    def __init__(self, world: World, num_envs: int, seed: int = 0, device: str = "cpu"):
        super().__init__(world, num_envs, seed, device)
        self.caster = AnalyticCaster(world, self.device)

    def _cast(self, ids: torch.Tensor | None) -> torch.Tensor:
        sel = slice(None) if ids is None else ids
        layout = self.layout.tensors(ids) if self.layout is not None else None
        return self._lidar_at(self.pose[sel], self.sim_steps[sel], self.world_steps[sel], layout)

    def _lidar_at(self, pose, sim_steps, world_steps, layout):
        # pure: the cast reads only its arguments, so the whole step can be compiled (envs/step_kernel.py)
        t = self.clock_times(sim_steps, world_steps) if self.caster.moving else None
        return self.caster.cast(self.lidar_origins(pose), self.beam_world_angles(pose), t, layout)
