"""URDF files for the world's bodies: walls (+ their collision mesh), obstacles, the goal marker and the robot.

Static primitives are one fixed body (obstacles.urdf); each moving primitive is its own body (moving_<k>.urdf,
its origin at the primitive's centre), which the pybullet engine moves every control step. How they collide is
`env.pybullet.collision`: "convex", a primitive's URDF geometry from `GEOMETRY` by kind (pybullet loads a URDF
cylinder as a convex hull), or "mesh", a static triangle mesh of its side faces from `OUTLINES` by kind
(obstacles.obj, moving_<k>.obj), the form the walls already take.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from envs.geometry import Shape
from envs.world import World

_WHITE, _GREY, _RED, _DARK = "1 1 1 1", "0.55 0.55 0.6 1", "0.9 0.1 0.1 1", "0.15 0.15 0.15 1"


def _geom_box(sx: float, sy: float, sz: float) -> str:
    return f'<geometry><box size="{sx:.6g} {sy:.6g} {sz:.6g}"/></geometry>'


def _geom_cyl(r: float, h: float) -> str:
    return f'<geometry><cylinder radius="{r:.6g}" length="{h:.6g}"/></geometry>'


def _shape(xyz: tuple[float, float, float], geom: str, rgba: str, collide: bool = True, yaw: float = 0.0) -> str:
    origin = f'<origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}" rpy="0 0 {yaw:.9g}"/>'
    vis = f'<visual>{origin}{geom}<material name="m{rgba.replace(" ", "_")}"><color rgba="{rgba}"/></material></visual>'
    return vis + (f"<collision>{origin}{geom}</collision>" if collide else "")


def _robot(name: str, body: str, concave: bool = False) -> str:
    # mass 0: a static body moved kinematically, never by the physics step
    link = '<link name="base" concave="yes">' if concave else '<link name="base">'
    return (
        f'<?xml version="1.0"?>\n<robot name="{name}">{link}<inertial><mass value="0"/>'
        f'<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>{body}</link></robot>\n'
    )


def _obj(vertices: np.ndarray, triangles: np.ndarray) -> str:
    """A triangle mesh as OBJ text (1-based vertex indices)."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles.tolist()]
    return "\n".join(lines) + "\n"


def walls_obj(world: World) -> str:
    """The walls' inner faces as a triangle mesh (OBJ): what the LiDAR, always inside the arena, can hit.

    pybullet casts a ray against this mesh ~4x faster than against the four wall boxes it bounds.
    """
    h, top = world.half, world.cfg["arena"]["wall_height"]
    corners = [(h, h), (-h, h), (-h, -h), (h, -h)]
    lines = []
    for i, (x0, y0) in enumerate(corners):
        x1, y1 = corners[(i + 1) % 4]
        lines += [f"v {x0:.6g} {y0:.6g} 0", f"v {x1:.6g} {y1:.6g} 0", f"v {x1:.6g} {y1:.6g} {top:.6g}",
                  f"v {x0:.6g} {y0:.6g} {top:.6g}"]
    for i in range(4):
        b = 4 * i + 1
        lines += [f"f {b} {b + 1} {b + 2}", f"f {b} {b + 2} {b + 3}"]
    return "\n".join(lines) + "\n"


def walls_urdf(world: World) -> str:
    """Walls: grey boxes to look at, their inner faces (walls.obj, a static concave mesh) to collide with."""
    body = "".join(_shape((w.x, w.y, w.h / 2), _geom_box(2 * w.hx, 2 * w.hy, w.h), _GREY, collide=False)
                   for w in world.walls)
    body += '<collision concave="yes"><origin xyz="0 0 0"/><geometry><mesh filename="walls.obj"/></geometry></collision>'
    return _robot("walls", body, concave=True)


GEOMETRY = {
    "circle": lambda s: _geom_cyl(s.radius, s.height),
    "box": lambda s: _geom_box(s.length, s.width, s.height),
}
"""A primitive's URDF geometry, by kind (its origin and yaw come from the shape)."""


OUTLINES = {
    "circle": lambda s, n: [(s.x + s.radius * math.cos(2 * math.pi * i / n), s.y + s.radius * math.sin(2 * math.pi * i / n))
                            for i in range(n)],
    "box": lambda s, n: s.corners(),
}
"""A primitive's outline, counter-clockwise, by kind (a circle: its inscribed n-gon): its mesh's side faces."""


def side_mesh(shapes: tuple[Shape, ...] | list[Shape], segments: int) -> tuple[np.ndarray, np.ndarray]:
    """The side faces of `shapes` (as placed) from z = 0 to their height: vertices [V, 3], triangles [T, 3].

    No caps: the LiDAR's rays are horizontal and meet only side faces.
    """
    vertices, triangles = [], []
    for s in shapes:
        ring = OUTLINES[s.kind](s, segments)
        base, n = sum(len(v) for v in vertices), len(ring)
        vertices.append(np.array([(x, y, z) for x, y in ring for z in (0.0, s.height)]))
        i = np.arange(n)
        b0, t0, b1, t1 = 2 * i, 2 * i + 1, 2 * ((i + 1) % n), 2 * ((i + 1) % n) + 1
        triangles.append(base + np.concatenate([np.stack([b0, b1, t1], 1), np.stack([b0, t1, t0], 1)]))
    if not vertices:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(vertices), np.concatenate(triangles)


def local(s: Shape) -> Shape:
    """The shape in its own frame (centre at the origin, yaw 0), static: what a moving body carries."""
    return replace(s, x=0.0, y=0.0, yaw=0.0, motion=None)


def _mesh_collision(name: str) -> str:
    return f'<collision concave="yes"><origin xyz="0 0 0"/><geometry><mesh filename="{name}"/></geometry></collision>'


def obstacles_urdf(world: World) -> str:
    """The static obstacles (cylinders, boxes): white, one fixed body."""
    if world.pybullet_collision == "mesh":  # look at the solids, collide with obstacles.obj
        body = "".join(_shape((s.x, s.y, s.height / 2), GEOMETRY[s.kind](s), _WHITE, collide=False, yaw=s.yaw)
                       for s in world.static)
        return _robot("obstacles", body + (_mesh_collision("obstacles.obj") if world.static else ""), concave=True)
    body = "".join(_shape((s.x, s.y, s.height / 2), GEOMETRY[s.kind](s), _WHITE, yaw=s.yaw) for s in world.static)
    return _robot("obstacles", body)


def moving_urdf(world: World, k: int) -> str:
    """Moving obstacle k: one body with its origin at the primitive's centre (placed by position and yaw)."""
    s, grey = world.moving[k], "0.85 0.85 0.85 1"
    if world.pybullet_collision == "mesh":
        body = _shape((0.0, 0.0, s.height / 2), GEOMETRY[s.kind](s), grey, collide=False)
        return _robot(f"moving_{k}", body + _mesh_collision(f"moving_{k}.obj"), concave=True)
    return _robot(f"moving_{k}", _shape((0.0, 0.0, s.height / 2), GEOMETRY[s.kind](s), grey))


def goal_urdf(world: World) -> str:
    """The red goal square: visual only, so rays and the robot pass through it."""
    s = world.cfg["goal"]["marker_size"]
    return _robot("goal", _shape((0, 0, 0.0025), _geom_box(s, s, 0.005), _RED, collide=False))


def robot_urdf(world: World) -> str:
    """A TurtleBot3 Burger outline: round footprint of the configured radius, wheels and the LiDAR turret."""
    r = world.cfg["robot"]
    rad, ws, wr, lh = r["radius"], r["wheel_separation"], r["wheel_radius"], world.cfg["lidar"]["height"]
    body = _shape((0, 0, 0.08), _geom_cyl(rad, 0.12), _DARK)
    body += "".join(_shape((0, s * ws / 2, wr), _geom_box(2 * wr, 0.018, 2 * wr), _DARK) for s in (1, -1))
    body += _shape((0, 0, lh), _geom_cyl(0.035, 0.03), _GREY)
    return _robot("turtlebot3_burger", body)


URDFS = {
    "walls.obj": walls_obj, "walls.urdf": walls_urdf, "obstacles.urdf": obstacles_urdf,
    "goal.urdf": goal_urdf, "robot.urdf": robot_urdf,
}


def write_urdfs(world: World, out_dir: str | Path) -> dict[str, Path]:
    """Write every URDF into out_dir (moving_<k>.urdf per moving obstacle); returns {file name: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    makers = {**URDFS, **{f"moving_{k}.urdf": (lambda w, k=k: moving_urdf(w, k)) for k in range(len(world.moving))}}
    if world.pybullet_collision == "mesh":  # the meshes the URDFs name
        n = world.mesh_segments
        if world.static:
            makers["obstacles.obj"] = lambda w: _obj(*side_mesh(w.static, n))
        for k in range(len(world.moving)):
            makers[f"moving_{k}.obj"] = lambda w, k=k: _obj(*side_mesh([local(w.moving[k])], n))
    for name, make in makers.items():
        paths[name] = out / name
        paths[name].write_text(make(world))
    return paths
