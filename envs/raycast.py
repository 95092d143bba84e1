"""Analytic 2-D ray casting in torch against circles and the arena's walls, for all envs at once."""

from __future__ import annotations

import torch

from envs.world import World


class AnalyticCaster:
    """Casts B rays from each of N origins; distances to the first hit, `range_max` where none.

    Geometry is the world's cylinders (circles in the beam plane) and the walls' inner faces; origins
    are inside the arena (a robot collides before it can leave it).
    """

    def __init__(self, world: World, device: torch.device | str, dtype: torch.dtype = torch.float32):
        kw = {"device": device, "dtype": dtype}
        self.range_max = float(world.cfg["lidar"]["range_max"])
        # circles [C]: centre and squared radius
        self.cx = torch.tensor([c.x for c in world.cylinders], **kw)
        self.cy = torch.tensor([c.y for c in world.cylinders], **kw)
        self.r2 = torch.tensor([c.r**2 for c in world.cylinders], **kw)
        # the walls' inner faces: the interior is |x|, |y| <= half (World builds the walls around it)
        self.half = float(world.half)

    def cast(self, origins: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
        """origins [N, 2], angles [N, B] (world frame) -> distances [N, B], in [0, range_max].

        A ray that starts inside a shape reads 0.
        """
        ux, uy = torch.cos(angles).unsqueeze(-1), torch.sin(angles).unsqueeze(-1)  # [N, B, 1]
        px, py = origins[:, 0, None, None], origins[:, 1, None, None]  # [N, 1, 1]
        t = torch.full_like(angles, self.range_max)
        if self.cx.numel():
            t = torch.minimum(t, self._circles(px, py, ux, uy))
        return torch.minimum(t, self._arena(px, py, ux, uy))

    def _circles(self, px, py, ux, uy) -> torch.Tensor:
        # |p + t u - c|^2 = r^2  ->  t^2 + 2 b t + k = 0,  b = (p - c).u,  k = |p - c|^2 - r^2
        fx, fy = px - self.cx, py - self.cy  # [N, 1, C]
        b = fx * ux + fy * uy  # [N, B, C]
        k = fx * fx + fy * fy - self.r2
        disc = b * b - k
        # nearest root t = -b - sqrt(disc); a ray starting inside (k < 0) hits at 0
        t = (-b - disc.clamp_min(0).sqrt()).clamp_min(0)
        hit = (disc >= 0) & ((b <= 0) | (k <= 0))
        return torch.where(hit, t, torch.inf).amin(-1)

    def _arena(self, px, py, ux, uy) -> torch.Tensor:
        # from inside |x|, |y| <= half, the ray leaves through x = half * sign(ux) or y = half * sign(uy):
        # t = min((half sign(ux) - px) / ux, (half sign(uy) - py) / uy); a zero component never binds
        tx = (torch.copysign(torch.full_like(ux, self.half), ux) - px) / ux
        ty = (torch.copysign(torch.full_like(uy, self.half), uy) - py) / uy
        return torch.minimum(tx.nan_to_num(torch.inf), ty.nan_to_num(torch.inf)).clamp_min(0).squeeze(-1)
