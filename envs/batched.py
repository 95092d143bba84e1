"""The batched engine: the world's geometry ray-cast analytically in torch for all envs at once."""

from __future__ import annotations

import torch

from envs.nav_env import NavVecEnv
from envs.raycast import AnalyticCaster
from envs.world import World


class BatchedNavEnv(NavVecEnv):
    """Same task as the pybullet engine; LiDAR by `AnalyticCaster` (a test holds the two equal)."""

    def __init__(self, world: World, num_envs: int, seed: int = 0, device: str = "cpu"):
        super().__init__(world, num_envs, seed, device)
        self.caster = AnalyticCaster(world, self.device)

    def _cast(self, ids: torch.Tensor | None) -> torch.Tensor:
        pose = self.pose if ids is None else self.pose[ids]
        t = self.motion_times(ids) if self.caster.moving else None
        layout = self.layout.tensors(ids) if self.layout is not None else None
        return self.caster.cast(self.lidar_origins(pose), self.beam_world_angles(pose), t, layout)
