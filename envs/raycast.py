"""Analytic 2-D ray casting in torch against the world's primitives and the arena's walls, for all envs at once.

Each primitive kind has its beam-plane form here (`FORMS`): a circle stays a circle, a box becomes its four edges
(segments). Static primitives are cast as one shared set; moving ones are placed per env at that env's simulated
time (`envs.geometry.positions_at`), so every env may see its own layout.
"""

from __future__ import annotations

import math

import torch

from envs.geometry import Shape, positions_at
from envs.world import World


def _circle_form(s: Shape, x: torch.Tensor, y: torch.Tensor, yaw: torch.Tensor):
    """Circles: centre [..., 1] and squared radius."""
    return "circles", (x.unsqueeze(-1), y.unsqueeze(-1), torch.full_like(x, s.radius**2).unsqueeze(-1))


def box_segments(x, y, yaw, length, width) -> tuple[torch.Tensor, ...]:
    """Boxes [...] (centre, yaw, length, width: tensors or numbers) -> their edges, start (ax, ay) and direction
    (ex, ey), each [..., 4] (corners counter-clockwise)."""
    c, sn = torch.cos(yaw).unsqueeze(-1), torch.sin(yaw).unsqueeze(-1)
    half_l = torch.as_tensor(length, dtype=x.dtype).unsqueeze(-1) / 2
    half_w = torch.as_tensor(width, dtype=x.dtype).unsqueeze(-1) / 2
    u = torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=x.dtype) * half_l
    v = torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=x.dtype) * half_w
    px, py = x.unsqueeze(-1) + c * u - sn * v, y.unsqueeze(-1) + sn * u + c * v
    qx, qy = torch.roll(px, -1, -1), torch.roll(py, -1, -1)
    return px, py, qx - px, qy - py


def _box_form(s: Shape, x: torch.Tensor, y: torch.Tensor, yaw: torch.Tensor):
    """Segments: the box's four edges."""
    return "segments", box_segments(x, y, yaw, s.length, s.width)


FORMS = {"circle": _circle_form, "box": _box_form}
"""The caster's form of a primitive, by kind: ("circles", (cx, cy, r2)) or ("segments", (ax, ay, ex, ey))."""


def _forms(shapes: list[Shape], x: torch.Tensor, y: torch.Tensor, yaw: torch.Tensor) -> dict[str, list[torch.Tensor]]:
    """Concatenated forms of `shapes` at positions x, y, yaw [..., len(shapes)]."""
    parts: dict[str, list[list[torch.Tensor]]] = {"circles": [], "segments": []}
    for j, s in enumerate(shapes):
        name, tensors = FORMS[s.kind](s, x[..., j], y[..., j], yaw[..., j])
        parts[name].append(tensors)
    return {k: [torch.cat(col, -1) for col in zip(*v, strict=True)] for k, v in parts.items() if v}


class AnalyticCaster:
    """Casts B rays from each of N origins; distances to the first hit, `range_max` where none.

    Origins are inside the arena (a robot collides before it can leave it), so the walls are the interior's
    four faces, cast in closed form.
    """

    def __init__(self, world: World, device: torch.device | str, dtype: torch.dtype = torch.float32):
        self.kw = {"device": device, "dtype": dtype}
        self.range_max = float(world.cfg["lidar"]["range_max"])
        self.half = float(world.half)
        static = list(world.static)
        as_t = lambda vals: torch.tensor(vals, dtype=torch.float64)  # noqa: E731
        forms = _forms(static, as_t([s.x for s in static]), as_t([s.y for s in static]),
                       as_t([s.yaw for s in static])) if static else {}
        self.static = {k: [t.to(**self.kw) for t in v] for k, v in forms.items()}
        self.moving = list(world.moving)

    def cast(self, origins: torch.Tensor, angles: torch.Tensor, t: torch.Tensor | dict[str, torch.Tensor] | None = None,
             layout: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """origins [N, 2], angles [N, B] (world frame), t [N] simulated times, or one per motion clock (an env's
        motion_times; needed with moving obstacles),
        layout: per-env random obstacles (envs.layout.LayoutSampler.tensors) -> distances [N, B], in
        [0, range_max]. A ray that starts inside a circle reads 0."""
        ux, uy = torch.cos(angles).unsqueeze(-1), torch.sin(angles).unsqueeze(-1)  # [N, B, 1]
        px, py = origins[:, 0, None, None], origins[:, 1, None, None]  # [N, 1, 1]
        d = torch.minimum(torch.full_like(angles, self.range_max), self._arena(px, py, ux, uy))
        groups = [self.static]
        if self.moving:
            if t is None:
                raise ValueError("cast() needs the envs' simulated times t: this world has moving obstacles.")
            t = {k: v.to(torch.float64) for k, v in t.items()} if isinstance(t, dict) else t.to(torch.float64)
            x, y, yaw = positions_at(self.moving, t)  # [N, M]
            per_env = _forms(self.moving, x, y, yaw)
            # [N, K] -> [N, 1, K]: one layout per env, broadcast over its beams
            groups.append({k: [v.to(**self.kw).unsqueeze(1) for v in vs] for k, vs in per_env.items()})
        if layout is not None:
            kw = self.kw
            one = lambda v: v.to(**kw).unsqueeze(1)  # noqa: E731  [N, K] -> [N, 1, K]
            g = {}
            if layout["cx"].shape[1]:
                g["circles"] = [one(layout["cx"]), one(layout["cy"]), one(layout["r"] ** 2)]
            if layout["bx"].shape[1]:
                seg = box_segments(layout["bx"], layout["by"], layout["byaw"], layout["blen"], layout["bwid"])
                g["segments"] = [one(v.flatten(1)) for v in seg]
            groups.append(g)
        for g in groups:
            if "circles" in g:
                d = torch.minimum(d, _circles(px, py, ux, uy, *g["circles"]))
            if "segments" in g:
                d = torch.minimum(d, _segments(px, py, ux, uy, *g["segments"]))
        return d

    def _arena(self, px, py, ux, uy) -> torch.Tensor:
        # from inside |x|, |y| <= half, the ray leaves through x = half * sign(ux) or y = half * sign(uy):
        # t = min((half sign(ux) - px) / ux, (half sign(uy) - py) / uy); a zero component never binds
        tx = (torch.copysign(torch.full_like(ux, self.half), ux) - px) / ux
        ty = (torch.copysign(torch.full_like(uy, self.half), uy) - py) / uy
        return torch.minimum(tx.nan_to_num(torch.inf), ty.nan_to_num(torch.inf)).clamp_min(0).squeeze(-1)


def _circles(px, py, ux, uy, cx, cy, r2) -> torch.Tensor:
    # |p + t u - c|^2 = r^2  ->  t^2 + 2 b t + k = 0,  b = (p - c).u,  k = |p - c|^2 - r^2
    fx, fy = px - cx, py - cy  # [N, 1, C]
    b = fx * ux + fy * uy  # [N, B, C]
    k = fx * fx + fy * fy - r2
    disc = b * b - k
    # nearest root t = -b - sqrt(disc); a ray starting inside (k < 0) hits at 0
    t = (-b - disc.clamp_min(0).sqrt()).clamp_min(0)
    hit = (disc >= 0) & ((b <= 0) | (k <= 0))
    return torch.where(hit, t, math.inf).amin(-1)


def _segments(px, py, ux, uy, ax, ay, ex, ey) -> torch.Tensor:
    # p + t u = a + s e:  t = (w x e) / (u x e),  s = (w x u) / (u x e),  w = a - p;  a hit has t >= 0, 0 <= s <= 1
    wx, wy = ax - px, ay - py  # [N, 1, S]
    denom = ux * ey - uy * ex  # [N, B, S]
    t = (wx * ey - wy * ex) / denom
    s = (wx * uy - wy * ux) / denom
    hit = (denom != 0) & (t >= 0) & (s >= 0) & (s <= 1)
    return torch.where(hit, t, math.inf).amin(-1)
