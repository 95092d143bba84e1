"""A world's obstacles as data: primitives (circles, oriented boxes), each static or moving, in one description.

    env.obstacles.shapes:
      - {kind: circle, x: 0.6, y: 0.6, radius: 0.15}
      - {kind: box, x: -2.0, y: -1.5, length: 1.0, width: 0.15, yaw: 0.0}
      - {kind: circle, x: 1.0, y: 1.0, radius: 0.15, motion: {type: rotate, center: [0, 0], period_s: 40}}
      - {kind: circle, x: 2.0, y: 2.0, radius: 0.12,
         motion: {type: waypoints, points: [[2, 2], [1.5, 1], ...], speed: 0.1}}

Every consumer reads the primitives from here and keys its own form by the primitive's `kind` (or a motion's
`type`): the batched caster (envs.raycast: circles and segments), the pybullet bodies (envs.urdf), free-space
sampling (`free` here), the render (envs.render) and the trajectory plot (`draw` here). Adding a kind is one
entry per table, found by its name.

A motion is a function of simulated time t: `pose_at(t)` gives the primitive's centre and yaw, for one t or a tensor
of them. Its `clock` says which time: "episode", seconds since the env's last reset (Gazebo's sim time restarts with
ROBOTIS's reset_simulation, humble), or "world", seconds since the env was created, never reset (jazzy's obstacle
plugins read std::chrono::steady_clock from when they loaded, and its reset_burger moves only the robot).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import torch

from envs.config import ConfigError, choose, require


@dataclass(frozen=True)
class Rotate:
    """Rigid rotation about `center`, counter-clockwise, one turn per `period_s` (negative: clockwise)."""

    center: tuple[float, float]
    period_s: float
    clock: str = "episode"

    def pose_at(self, x: float, y: float, yaw: float, t: torch.Tensor) -> tuple[torch.Tensor, ...]:
        a = t * (2 * math.pi / self.period_s)
        cx, cy = self.center
        c, s = torch.cos(a), torch.sin(a)
        return cx + c * (x - cx) - s * (y - cy), cy + s * (x - cx) + c * (y - cy), yaw + a

    def samples(self) -> torch.Tensor:
        """Times covering one period, for checks (inside the arena, clear of the static shapes)."""
        return torch.linspace(0, abs(self.period_s), 65, dtype=torch.float64)


@dataclass(frozen=True)
class Waypoints:
    """Along the closed polyline `points` at constant `speed` (m/s), from points[0]; yaw unchanged.

    The path is closed (the last point back to the first) and repeats: ROBOTIS's stage-4 plugins
    (turtlebot3_gazebo/src/obstacle{1,2}.cpp, jazzy) move their cylinders this way.
    """

    points: tuple[tuple[float, float], ...]
    speed: float
    clock: str = "episode"

    def _legs(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        p = torch.tensor(self.points, dtype=torch.float64)
        q = torch.roll(p, -1, 0)  # leg k runs p[k] -> p[k + 1], the last one back to p[0]
        length = torch.linalg.vector_norm(q - p, dim=1)
        return p, q, length

    @property
    def period_s(self) -> float:
        return float(self._legs()[2].sum()) / self.speed

    @functools.cached_property
    def _loop_length(self) -> float:
        # the path's length as a number, computed once from the data: pose_at uses it as a constant, so a traced
        # step (envs/step_kernel.py) reads no tensor's value
        return float(torch.cumsum(self._legs()[2], 0)[-1])

    def pose_at(self, x: float, y: float, yaw: float, t: torch.Tensor) -> tuple[torch.Tensor, ...]:
        p, q, length = self._legs()
        ends = torch.cumsum(length, 0)
        dist = torch.remainder(t.to(torch.float64) * self.speed, self._loop_length)
        k = torch.searchsorted(ends, dist, right=True).clamp(max=len(ends) - 1)
        start = ends[k] - length[k]
        f = ((dist - start) / length[k].clamp_min(1e-12)).unsqueeze(-1)
        xy = p[k] + f * (q[k] - p[k])
        # the primitive's own centre (x, y) sits at points[0] at t = 0: the path moves it rigidly
        dx, dy = x - self.points[0][0], y - self.points[0][1]
        return (xy[..., 0] + dx).to(t.dtype), (xy[..., 1] + dy).to(t.dtype), torch.full_like(t, yaw)

    def samples(self) -> torch.Tensor:
        return torch.linspace(0, self.period_s, 257, dtype=torch.float64)


CLOCKS = ("episode", "world")
"""What a motion's time counts from: the env's last reset, or its creation (see the module's docstring)."""


def _clock(m: dict[str, Any], key: str) -> str:
    c = m.get("clock", "episode")
    require(c in CLOCKS, f"{key}.clock", c, "must be one of " + ", ".join(CLOCKS))
    return c


def _rotate(m: dict[str, Any], key: str) -> Rotate:
    c = m.get("center", [0.0, 0.0])
    require(isinstance(c, list | tuple) and len(c) == 2, f"{key}.center", c, "must be [x, y]")
    p = m.get("period_s")
    require(isinstance(p, int | float) and p != 0, f"{key}.period_s", p, "must be a non-zero number of seconds")
    return Rotate((float(c[0]), float(c[1])), float(p), _clock(m, key))


def _waypoints(m: dict[str, Any], key: str) -> Waypoints:
    pts = m.get("points")
    ok = isinstance(pts, list | tuple) and len(pts) >= 2 and all(isinstance(p, list | tuple) and len(p) == 2
                                                               for p in pts)
    require(ok, f"{key}.points", pts, "must be a list of >= 2 points [x, y]")
    v = m.get("speed")
    require(isinstance(v, int | float) and v > 0, f"{key}.speed", v, "must be a speed > 0 m/s")
    w = Waypoints(tuple((float(a), float(b)) for a, b in pts), float(v), _clock(m, key))
    require(float(w._legs()[2].sum()) > 0, f"{key}.points", pts, "must not all be the same point")
    return w


MOTIONS: dict[str, Callable[[dict[str, Any], str], Any]] = {"rotate": _rotate, "waypoints": _waypoints}
"""Motion types by name: a builder from the config mapping (and its key, for errors)."""


@dataclass(frozen=True)
class Shape:
    """One primitive: `kind` "circle" (radius) or "box" (length along its yaw, width across), at (x, y, yaw).

    `motion` None: static. `height` is the body's height in pybullet (the LiDAR plane must cut it).
    """

    kind: str
    x: float
    y: float
    yaw: float = 0.0
    radius: float = 0.0
    length: float = 0.0
    width: float = 0.0
    height: float = 0.5
    motion: Rotate | Waypoints | None = field(default=None)

    @property
    def moving(self) -> bool:
        return self.motion is not None

    def at(self, t: float) -> Shape:
        """The static shape this one is at time t."""
        if self.motion is None:
            return self
        x, y, yaw = self.motion.pose_at(self.x, self.y, self.yaw, torch.tensor(float(t), dtype=torch.float64))
        return replace(self, x=float(x), y=float(y), yaw=float(yaw), motion=None)

    def corners(self) -> list[tuple[float, float]]:
        """A box's four corners, counter-clockwise (a circle: its four axis extremes, for bounds)."""
        if self.kind == "circle":
            r = self.radius
            return [(self.x + r, self.y), (self.x, self.y + r), (self.x - r, self.y), (self.x, self.y - r)]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        return [(self.x + c * u - s * v, self.y + s * u + c * v) for u, v in ((hl, -hw), (hl, hw), (-hl, hw),
                                                                               (-hl, -hw))]


def _circle(d: dict[str, Any], key: str) -> dict[str, Any]:
    r = d.get("radius")
    require(isinstance(r, int | float) and r > 0, f"{key}.radius", r, "must be a radius > 0 m")
    return {"radius": float(r)}


def _box(d: dict[str, Any], key: str) -> dict[str, Any]:
    out = {}
    for k in ("length", "width"):
        v = d.get(k)
        require(isinstance(v, int | float) and v > 0, f"{key}.{k}", v, "must be a size > 0 m")
        out[k] = float(v)
    return out


KINDS: dict[str, Callable[[dict[str, Any], str], dict[str, Any]]] = {"circle": _circle, "box": _box}
"""Primitive kinds by name: the size fields each reads from its config mapping."""
_FIELDS = {"kind", "x", "y", "yaw", "radius", "length", "width", "height", "motion"}


def shape_from_cfg(d: Any, key: str, default_height: float) -> Shape:
    """One primitive from its config mapping; ConfigError names the first bad field."""
    require(isinstance(d, dict), key, d, "must be a mapping such as {kind: circle, x: 0, y: 0, radius: 0.1}")
    sizes = choose(KINDS, f"{key}.kind", d.get("kind"))
    kind = d["kind"]
    unknown = sorted(set(d) - _FIELDS)
    require(not unknown, key, d, f"has unknown fields {unknown}; allowed: {sorted(_FIELDS)}")
    for k in ("x", "y"):
        require(isinstance(d.get(k), int | float) and not isinstance(d.get(k), bool), f"{key}.{k}", d.get(k),
                "must be a number (m)")
    motion = None
    if d.get("motion") is not None:
        m = d["motion"]
        require(isinstance(m, dict), f"{key}.motion", m, "must be a mapping with a type")
        motion = choose(MOTIONS, f"{key}.motion.type", m.get("type"))(m, f"{key}.motion")
    h = d.get("height", default_height)
    require(isinstance(h, int | float) and h > 0, f"{key}.height", h, "must be a height > 0 m")
    return Shape(kind, float(d["x"]), float(d["y"]), float(d.get("yaw", 0.0)), height=float(h), motion=motion,
                 **sizes(d, key))


# ---- free space: which points lie at least a margin from a shape's surface --------------------------------

def _circle_free(s: Shape, px: torch.Tensor, py: torch.Tensor, margin: float) -> torch.Tensor:
    # |p - c| >= r + margin, in the points' dtype (the spawn grid of stage 2 is defined by this comparison)
    return torch.hypot(px - s.x, py - s.y) >= s.radius + margin


def _box_free(s: Shape, px: torch.Tensor, py: torch.Tensor, margin: float) -> torch.Tensor:
    return _box_distance(s, px.double(), py.double()) >= margin


def _box_distance(s: Shape, px: torch.Tensor, py: torch.Tensor) -> torch.Tensor:
    # into the box frame; signed distance of a rectangle (outside: Euclidean, inside: minus the depth)
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    dx, dy = px - s.x, py - s.y
    u, v = (c * dx + sn * dy).abs() - s.length / 2, (-sn * dx + c * dy).abs() - s.width / 2
    outside = torch.hypot(u.clamp_min(0), v.clamp_min(0))
    return outside + torch.minimum(torch.maximum(u, v), torch.zeros_like(u))


FREE: dict[str, Callable[[Shape, torch.Tensor, torch.Tensor, float], torch.Tensor]] = {
    "circle": _circle_free, "box": _box_free}
"""Whether points [K] lie at least `margin` from a primitive's surface (outside it), by kind."""


def free(shapes: tuple[Shape, ...], half: float, points: torch.Tensor, margin: float, t: float = 0.0) -> torch.Tensor:
    """Whether each point [K, 2] lies >= `margin` from every wall face and shape surface at time t. [K] bool"""
    px, py = points[:, 0], points[:, 1]
    ok = torch.maximum(px.abs(), py.abs()) <= half - margin + 1e-6
    for s in shapes:
        ok &= FREE[s.kind](s.at(t), px, py, margin)
    return ok


def _overlap(a: Shape, b: Shape) -> bool:
    """Whether two static primitives overlap (touching is allowed): polygon points against signed distances."""
    if a.kind == "circle" and b.kind == "circle":
        return math.hypot(a.x - b.x, a.y - b.y) < a.radius + b.radius - 1e-9
    if a.kind == "circle":
        a, b = b, a
    if b.kind == "circle":  # a box and a circle
        return float(_box_distance(a, torch.tensor([b.x], dtype=torch.float64),
                                   torch.tensor([b.y], dtype=torch.float64))) < b.radius - 1e-9
    # two boxes: separating axis test on both boxes' edge normals
    pa, pb = a.corners(), b.corners()
    for yaw in (a.yaw, a.yaw + math.pi / 2, b.yaw, b.yaw + math.pi / 2):
        n = (math.cos(yaw), math.sin(yaw))
        ra = [x * n[0] + y * n[1] for x, y in pa]
        rb = [x * n[0] + y * n[1] for x, y in pb]
        if max(ra) <= min(rb) + 1e-9 or max(rb) <= min(ra) + 1e-9:
            return False
    return True


def check_shapes(shapes: tuple[Shape, ...], keys: list[str], half: float, outer: float) -> None:
    """Each shape inside the arena (its centre in the interior, no part beyond the walls' outer faces, at every
    sampled time of its motion); static shapes do not overlap one another. Raises ConfigError."""
    for s, key in zip(shapes, keys, strict=True):
        times = s.motion.samples() if s.motion is not None else torch.zeros(1, dtype=torch.float64)
        for t in times.tolist():
            p = s.at(t)
            inside = max(abs(p.x), abs(p.y)) < half and max(max(abs(x), abs(y)) for x, y in p.corners()) <= \
                outer + 1e-4  # yaw 1.5708 is pi/2 to 4e-6: a wall to the outer face stays inside
            when = f" at t = {t:.1f} s of its motion" if s.moving else ""
            require(inside, key, f"{s.kind} at ({p.x:.3g}, {p.y:.3g})", f"it leaves the arena{when}: its centre must "
                    f"lie inside |x|, |y| < {half:g} and no part beyond the walls at |x|, |y| = {outer:g}")
    static = [(s, k) for s, k in zip(shapes, keys, strict=True) if not s.moving]
    for i, (a, ka) in enumerate(static):
        for b, kb in static[i + 1:]:
            if _overlap(a, b):
                raise ConfigError(f"{kb} = {b.kind} at ({b.x:g}, {b.y:g}) is invalid: it overlaps {ka} "
                                  f"({a.kind} at ({a.x:g}, {a.y:g})); static primitives must not overlap.")


def positions_at(shapes: tuple[Shape, ...], t: torch.Tensor | dict[str, torch.Tensor],
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Centres and yaws of the moving `shapes` at per-env times t [N], one tensor for every clock or one per clock
    ({"episode": [N], "world": [N]}, an env's `motion_times`): x, y, yaw each [N, M]."""
    xs, ys, yaws = [], [], []
    for s in shapes:
        x, y, yaw = s.motion.pose_at(s.x, s.y, s.yaw, t[s.motion.clock] if isinstance(t, dict) else t)
        xs.append(x), ys.append(y), yaws.append(yaw)
    return torch.stack(xs, 1), torch.stack(ys, 1), torch.stack(yaws, 1)


def draw(ax: Any, shapes: tuple[Shape, ...], t: float = 0.0, paths: bool = True) -> None:
    """Draw the shapes at time t on a matplotlib axis (moving ones grey, with their path dashed)."""
    import matplotlib.patches as mpatches

    for s in shapes:
        p = s.at(t)
        face = "0.85" if s.moving else "white"
        ax.add_patch(PATCHES[p.kind](p, mpatches, face))
        if paths and s.moving:
            times = s.motion.samples()
            x, y, _ = s.motion.pose_at(s.x, s.y, s.yaw, times)
            ax.plot(x.numpy(), y.numpy(), ls="--", lw=0.8, color="0.45")


PATCHES: dict[str, Callable[[Shape, Any, str], Any]] = {
    "circle": lambda s, mp, face: mp.Circle((s.x, s.y), s.radius, facecolor=face, edgecolor="black"),
    "box": lambda s, mp, face: mp.Polygon(s.corners(), closed=True, facecolor=face, edgecolor="black"),
}
"""matplotlib patch of a primitive, by kind."""
