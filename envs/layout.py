"""Randomised obstacle layouts (env.layout): each env draws its own circles and boxes at every episode reset.

    env.layout:
      randomize: true
      stream: train          # or heldout: a separate seed stream, so held-out layouts are never trained on
      circles: {count: [2, 5], radius: [0.1, 0.2]}
      boxes: {count: [0, 2], length: [0.4, 1.0], width: [0.1, 0.2], yaw: [-3.1416, 3.1416]}
      clearance: 0.35        # m between obstacles (their bounding circles) and from the walls
      keep_clear: 0.5        # m around the spawn and the first goal, where no obstacle is placed

The layout's obstacles come on top of the world's own (env.obstacles). Draws are seeded from the env seed and the
stream, with their own generator: the task's random numbers (goals, spawns, noise) are the same with or without
them. Every env holds max-count slots per kind; an unused slot sits far outside the arena, where no beam reaches.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from envs.config import ConfigError, choose, require
from envs.geometry import Shape, free

STREAMS = {"train": 0, "heldout": 1}
"""Seed streams of layouts: the generator's seed is (seed * 2 + stream) mixed, so no two (seed, stream) share one."""
PARKED = 1.0e4  # where an unused slot sits (m): beyond every beam's range_max
TRIES = 256  # candidate positions per slot and draw


def _range(d: dict[str, Any], key: str, name: str, low: float = 0.0, integer: bool = False) -> tuple[float, float]:
    v = d.get(name)
    ok = isinstance(v, list | tuple) and len(v) == 2 and all(isinstance(x, int | float) for x in v) \
        and low <= v[0] <= v[1] and (not integer or all(float(x).is_integer() for x in v))
    kind = "integers" if integer else "numbers"
    require(ok, f"{key}.{name}", v, f"must be [low, high], {kind} with {low:g} <= low <= high")
    return float(v[0]), float(v[1])


class LayoutSampler:
    """Per-env random layouts: circles cx, cy, r [N, C] and boxes x, y, yaw, length, width [N, B]."""

    def __init__(self, cfg: dict[str, Any], half: float, keep: list[list[float]], fixed: tuple[Shape, ...],
                 num_envs: int, seed: int, device: torch.device):
        key = "env.layout"
        stream = choose(STREAMS, f"{key}.stream", cfg.get("stream", "train"))
        c, b = cfg.get("circles") or {}, cfg.get("boxes") or {}
        self.c_count = tuple(int(x) for x in _range(c, f"{key}.circles", "count", integer=True))
        self.radius = _range(c, f"{key}.circles", "radius", low=1e-3) if self.c_count[1] else (0.0, 0.0)
        self.b_count = tuple(int(x) for x in _range(b, f"{key}.boxes", "count", integer=True))
        if self.b_count[1]:
            self.length = _range(b, f"{key}.boxes", "length", low=1e-3)
            self.width = _range(b, f"{key}.boxes", "width", low=1e-3)
            self.yaw = _range(b, f"{key}.boxes", "yaw", low=-math.inf) if b.get("yaw") is not None \
                else (-math.pi, math.pi)
        self.clearance = float(cfg.get("clearance", 0.3))
        self.keep_clear = float(cfg.get("keep_clear", 0.5))
        require(self.clearance >= 0, f"{key}.clearance", self.clearance, "must be >= 0 m")
        self.height = float(cfg.get("height", 0.5))
        self.half, self.keep, self.fixed, self.device = half, torch.tensor(keep, dtype=torch.float64), fixed, device
        self._check_room()
        self.gen = torch.Generator().manual_seed((int(seed) * 2 + stream) * 0x9E3779B1 % (2**63 - 1))
        n, nc, nb = num_envs, self.c_count[1], self.b_count[1]
        z = lambda k: torch.full((n, k), PARKED, dtype=torch.float64)  # noqa: E731
        self.cx, self.cy, self.r = z(nc), z(nc), torch.zeros(n, nc, dtype=torch.float64)
        self.bx, self.by = z(nb), z(nb)
        self.byaw, self.blen, self.bwid = (torch.zeros(n, nb, dtype=torch.float64) for _ in range(3))
        self.draw(torch.arange(n))

    def _check_room(self) -> None:
        """ConfigError unless the fewest obstacles at their largest sizes fit, many times over (checked once, with
        a generator of its own, so a run never fails mid-way: a later draw that finds no room places fewer)."""
        self.gen = torch.Generator().manual_seed(0)
        big_box = math.hypot(self.length[1], self.width[1]) / 2 if self.b_count[1] else 0.0
        for _ in range(8):
            placed: list[tuple[float, float, float]] = []
            for rad, n, what in ((self.radius[1], self.c_count[0], "circles"), (big_box, self.b_count[0], "boxes")):
                for _ in range(n):
                    if self._place(rad, placed) is None:
                        counts = self.c_count if what == "circles" else self.b_count
                        raise ConfigError(
                            f"env.layout.{what}.count = {list(counts)} is invalid: the layout ranges leave no free "
                            f"room in the {2 * self.half:g} m arena (the largest sizes, env.layout.clearance = "
                            f"{self.clearance:g}, env.layout.keep_clear = {self.keep_clear:g} around the spawn and "
                            "first goal); use fewer or smaller obstacles.")

    def _uniform(self, k: int, low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(k, generator=self.gen, dtype=torch.float64)

    def draw(self, ids: torch.Tensor) -> None:
        """A fresh layout for each env of `ids` (counts, sizes and positions from the configured ranges)."""
        for i in ids.tolist():
            placed: list[tuple[float, float, float]] = []  # (x, y, bounding radius)
            nc = int(torch.randint(self.c_count[0], self.c_count[1] + 1, (1,), generator=self.gen))
            nb = int(torch.randint(self.b_count[0], self.b_count[1] + 1, (1,), generator=self.gen))
            self.cx[i], self.cy[i], self.r[i] = PARKED, PARKED, 0.0
            self.bx[i], self.by[i] = PARKED, PARKED
            # a shape that finds no room after TRIES candidates is left out (fewer obstacles this episode)
            for j in range(nc):
                rad = float(self._uniform(1, *self.radius))
                if (xy := self._place(rad, placed)) is not None:
                    self.cx[i, j], self.cy[i, j], self.r[i, j] = *xy, rad
            for j in range(nb):
                length, width = float(self._uniform(1, *self.length)), float(self._uniform(1, *self.width))
                yaw = float(self._uniform(1, *self.yaw))
                if (xy := self._place(math.hypot(length, width) / 2, placed)) is not None:
                    self.bx[i, j], self.by[i, j] = xy
                    self.byaw[i, j], self.blen[i, j], self.bwid[i, j] = yaw, length, width

    def _place(self, rad: float, placed: list[tuple[float, float, float]]) -> tuple[float, float] | None:
        """A centre for a shape of bounding radius `rad`, clear of the walls, the kept points, the world's own
        obstacles and the shapes already placed (appended to `placed`); None when no candidate is."""
        lim = self.half - rad - self.clearance
        if lim > 0:
            xy = (torch.rand(TRIES, 2, generator=self.gen, dtype=torch.float64) * 2 - 1) * lim
            ok = (torch.cdist(xy, self.keep) >= self.keep_clear + rad).all(1)
            ok &= free(self.fixed, self.half, xy, rad + self.clearance)
            for x, y, r in placed:
                ok &= torch.hypot(xy[:, 0] - x, xy[:, 1] - y) >= r + rad + self.clearance
            hits = ok.nonzero()
            if len(hits):
                x, y = (float(v) for v in xy[int(hits[0])])
                placed.append((x, y, rad))
                return x, y
        return None

    # ---- what the consumers read ---------------------------------------------------------------------------
    def shapes(self, i: int) -> tuple[Shape, ...]:
        """Env i's layout as primitives (the pybullet bodies, plots)."""
        out = [Shape("circle", float(x), float(y), radius=float(r), height=self.height)
               for x, y, r in zip(self.cx[i], self.cy[i], self.r[i]) if r > 0]
        out += [Shape("box", float(x), float(y), yaw=float(a), length=float(ln), width=float(w), height=self.height)
                for x, y, a, ln, w in zip(self.bx[i], self.by[i], self.byaw[i], self.blen[i], self.bwid[i])
                if x < PARKED]
        return tuple(out)

    def free(self, ids: torch.Tensor, points: torch.Tensor, margin: float) -> torch.Tensor:
        """points [K, M, 2] per env of ids [K]: whether each lies >= margin from every layout obstacle. [K, M]"""
        p = points.to(torch.float64)
        ok = torch.ones(p.shape[:2], dtype=torch.bool)
        if self.cx.shape[1]:
            d = torch.hypot(p[:, :, None, 0] - self.cx[ids][:, None], p[:, :, None, 1] - self.cy[ids][:, None])
            ok &= (d >= self.r[ids][:, None] + margin).all(-1)
        if self.bx.shape[1]:
            c, s = torch.cos(self.byaw[ids])[:, None], torch.sin(self.byaw[ids])[:, None]
            dx, dy = p[:, :, None, 0] - self.bx[ids][:, None], p[:, :, None, 1] - self.by[ids][:, None]
            u = (c * dx + s * dy).abs() - self.blen[ids][:, None] / 2
            v = (-s * dx + c * dy).abs() - self.bwid[ids][:, None] / 2
            dist = torch.hypot(u.clamp_min(0), v.clamp_min(0)) + torch.minimum(torch.maximum(u, v), torch.zeros_like(u))
            ok &= (dist >= margin).all(-1)
        return ok.to(points.device)

    LAYOUT = ("cx", "cy", "r", "bx", "by", "byaw", "blen", "bwid")

    def state(self) -> dict[str, torch.Tensor]:
        """Every env's layout and the generator's state: what a checkpoint resumes from."""
        return {**{k: getattr(self, k).clone() for k in self.LAYOUT}, "gen": self.gen.get_state()}

    def set_state(self, state: dict[str, torch.Tensor]) -> None:
        for k in self.LAYOUT:
            getattr(self, k).copy_(state[k])
        self.gen.set_state(state["gen"])

    def tensors(self, ids: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """The envs' layouts as tensors [K, slots] for the caster."""
        pick = (lambda t: t) if ids is None else (lambda t: t[ids.cpu()])  # noqa: E731
        return {"cx": pick(self.cx), "cy": pick(self.cy), "r": pick(self.r), "bx": pick(self.bx),
                "by": pick(self.by), "byaw": pick(self.byaw), "blen": pick(self.blen), "bwid": pick(self.bwid)}
