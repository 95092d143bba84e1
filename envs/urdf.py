"""URDF files for the world's bodies: the arena (walls + cylinders), the goal marker and the robot."""

from __future__ import annotations

from pathlib import Path

from envs.world import World

_WHITE, _GREY, _RED, _DARK = "1 1 1 1", "0.55 0.55 0.6 1", "0.9 0.1 0.1 1", "0.15 0.15 0.15 1"


def _geom_box(sx: float, sy: float, sz: float) -> str:
    return f'<geometry><box size="{sx:.6g} {sy:.6g} {sz:.6g}"/></geometry>'


def _geom_cyl(r: float, h: float) -> str:
    return f'<geometry><cylinder radius="{r:.6g}" length="{h:.6g}"/></geometry>'


def _shape(xyz: tuple[float, float, float], geom: str, rgba: str, collide: bool = True) -> str:
    origin = f'<origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}"/>'
    vis = f'<visual>{origin}{geom}<material name="m{rgba.replace(" ", "_")}"><color rgba="{rgba}"/></material></visual>'
    return vis + (f"<collision>{origin}{geom}</collision>" if collide else "")


def _robot(name: str, body: str) -> str:
    # mass 0: a static body moved kinematically, never by the physics step
    return (
        f'<?xml version="1.0"?>\n<robot name="{name}"><link name="base"><inertial><mass value="0"/>'
        f'<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>{body}</link></robot>\n'
    )


def arena_urdf(world: World) -> str:
    """Walls (grey boxes) and obstacles (white cylinders) as one fixed body."""
    body = "".join(_shape((w.x, w.y, w.h / 2), _geom_box(2 * w.hx, 2 * w.hy, w.h), _GREY) for w in world.walls)
    body += "".join(_shape((c.x, c.y, c.h / 2), _geom_cyl(c.r, c.h), _WHITE) for c in world.cylinders)
    return _robot("arena", body)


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


URDFS = {"arena.urdf": arena_urdf, "goal.urdf": goal_urdf, "robot.urdf": robot_urdf}


def write_urdfs(world: World, out_dir: str | Path) -> dict[str, Path]:
    """Write every URDF into out_dir; returns {file name: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, make in URDFS.items():
        paths[name] = out / name
        paths[name].write_text(make(world))
    return paths
