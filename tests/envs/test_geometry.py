"""Worlds as data (envs/geometry.py): boxes and moving obstacles, hand-computed LiDAR readings, the ROBOTIS stages on
both engines beam by beam, and bad primitives refused in one sentence."""

from __future__ import annotations

import math

import pytest
import torch

import envs
from envs.geometry import Rotate, Shape, Waypoints, free
from envs.nav_env import beam_angles
from tests.conftest import make_env

BACKENDS = ["batched", "pybullet"]
# the engines the hand-computed readings hold for: pybullet in both collision forms (env.pybullet.collision; mesh is
# the default)
ENGINES = {"batched": ("batched", {}), "pybullet-convex": ("pybullet", {"pybullet.collision": "convex"}),
           "pybullet-mesh": ("pybullet", {"pybullet.collision": "mesh"})}
MESH = {"pybullet.collision": "mesh"}
DT = 0.2  # control step of every stage (s)


def stage(n: int):
    return envs.load_env_cfg(f"turtlebot3_stage{n}")


def ranges_at(cfg, engine, pose, steps=0, **overrides):
    backend, extra = ENGINES[engine]
    env = make_env(cfg, 1, backend, **extra, **overrides)
    obs = env.reset_to(torch.tensor([pose]), torch.tensor([[0.0, 0.0]]), steps=torch.tensor([steps]))["policy"][0]
    return obs[:24]


# ---- hand-computed readings ------------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", ENGINES)
def test_box_wall_hand_computed(env_cfg, backend):
    # one wall 1.0 x 0.15 across x = 1.0 (yaw pi/2: its length runs along y), in stage 2 without its cylinders
    wall = {"kind": "box", "x": 1.0, "y": 0.0, "length": 1.0, "width": 0.15, "yaw": math.pi / 2}
    kw = {"obstacles.positions": [], "obstacles.shapes": [wall]}
    r = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0), **kw)
    # beam 0 hits the near face x = 1.0 - 0.075 = 0.925
    assert float(r[0]) == pytest.approx(0.925, abs=2e-3)
    # beam 1 (15 deg): x = 0.925 at distance 0.925 / cos 15 = 0.9576, y = 0.2479 (inside |y| <= 0.5): a hit
    assert float(r[1]) == pytest.approx(0.925 / math.cos(math.radians(15)), abs=2e-3)
    # beam 2 (30 deg) at x = 0.925 is at y = 0.534 > 0.5, past the wall's end: the arena wall x = 1.85 reads instead,
    # 1.85 / cos 30 = 2.1362
    assert float(r[2]) == pytest.approx(1.85 / math.cos(math.radians(30)), abs=2e-3)
    # from behind the wall, facing -x (beam 0 at yaw pi): the far face x = 1.075 is 0.425 from x = 1.5
    r = ranges_at(env_cfg, backend, (1.5, 0.2, math.pi), **kw)
    assert float(r[0]) == pytest.approx(0.425, abs=2e-3)


@pytest.mark.parametrize("backend", ENGINES)
def test_moving_obstacles_hand_computed(env_cfg, backend):
    # a cylinder r 0.15 at (1, 0), turning about the origin once per 40 s: at t = 10 s (50 steps) it is at (0, 1)
    spin = {"kind": "circle", "x": 1.0, "y": 0.0, "radius": 0.15,
            "motion": {"type": "rotate", "center": [0.0, 0.0], "period_s": 40.0}}
    kw = {"obstacles.positions": [], "obstacles.shapes": [spin]}
    at0 = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0), steps=0, **kw)
    at10 = ranges_at(env_cfg, backend, (0.0, 0.0, 0.0), steps=50, **kw)
    assert float(at0[0]) == pytest.approx(0.85, abs=2e-3)  # straight ahead at t = 0
    assert float(at10[6]) == pytest.approx(0.85, abs=2e-3)  # beam 6 (90 deg) at t = 10 s
    assert float(at10[0]) == pytest.approx(1.85, abs=2e-3)  # gone from ahead: the wall
    # waypoints (1, -1) -> (1, 1) at 0.1 m/s: at t = 15 s (75 steps) the centre is at (1, 0.5)
    walk = {"kind": "circle", "x": 1.0, "y": -1.0, "radius": 0.15,
            "motion": {"type": "waypoints", "points": [[1.0, -1.0], [1.0, 1.0]], "speed": 0.1}}
    kw = {"obstacles.positions": [], "obstacles.shapes": [walk]}
    r = ranges_at(env_cfg, backend, (0.0, 0.5, 0.0), steps=75, **kw)
    assert float(r[0]) == pytest.approx(0.85, abs=2e-3)
    # after the turn at (1, 1) it comes back: t = 25 s is 2.5 m along the closed path, 0.5 m back down, at (1, 0.5)
    r = ranges_at(env_cfg, backend, (0.0, 0.5, 0.0), steps=125, **kw)
    assert float(r[0]) == pytest.approx(0.85, abs=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_world_clock_runs_on_through_episode_resets(env_cfg, backend):
    # a cylinder r 0.15 at (1, 0) turning once per 40 s; timeouts every 25 steps. After 50 steps standing at the
    # origin the episode clock is back at 0 (the obstacle at (1, 0): beam 0 reads 0.85) and the world clock at
    # 10 s (the obstacle at (0, 1): beam 6 reads 0.85, beam 0 the wall)
    for clock, ahead, left in (("episode", 0.85, 1.85), ("world", 1.85, 0.85)):
        spin = {"kind": "circle", "x": 1.0, "y": 0.0, "radius": 0.15,
                "motion": {"type": "rotate", "center": [0.0, 0.0], "period_s": 40.0, "clock": clock}}
        env = make_env(env_cfg, 1, backend, **{"obstacles.positions": [], "obstacles.shapes": [spin],
                                               "max_episode_steps": 25})
        env.reset()
        for _ in range(50):
            obs, *_ = env.step(torch.tensor([[-1.0, 0.0]]))
        assert (int(env.sim_steps[0]), int(env.world_steps[0])) == (0, 50)
        r = obs["policy"][0]
        assert float(r[0]) == pytest.approx(ahead, abs=2e-3), clock
        assert float(r[6]) == pytest.approx(left, abs=2e-3), clock


@pytest.mark.parametrize("n_stage", [1, 2, 3, 4])
def test_walls_are_half_a_metre_high_in_every_stage(n_stage):
    # turtlebot3_square/model.sdf (noetic, stages 1-2): size 4 0.15 0.5; turtlebot3_dqn_world (ROS 2): 0.5 too
    world = envs.World.from_cfg(stage(n_stage))
    assert {w.h for w in world.walls} == {0.5}


def test_motions_as_functions_of_time():
    t = torch.tensor([0.0, 10.0, 20.0, 40.0], dtype=torch.float64)
    x, y, yaw = Rotate((0.0, 0.0), 40.0).pose_at(1.0, 0.0, 0.0, t)
    assert torch.allclose(x, torch.tensor([1.0, 0.0, -1.0, 1.0], dtype=torch.float64), atol=1e-12)
    assert torch.allclose(y, torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=torch.float64), atol=1e-12)
    assert torch.allclose(yaw, t * (2 * math.pi / 40))
    # a square of side 1 at 0.5 m/s: 8 s per loop; t = 3 s is 1.5 m along, on the second leg at (1, 0.5)
    w = Waypoints(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)), 0.5)
    assert w.period_s == pytest.approx(8.0)
    x, y, _ = w.pose_at(0.0, 0.0, 0.0, torch.tensor([3.0, 11.0, 7.5], dtype=torch.float64))
    assert x.tolist() == pytest.approx([1.0, 1.0, 0.0]) and y.tolist() == pytest.approx([0.5, 0.5, 0.25])


def test_free_space_sampling_keeps_clear_of_boxes():
    wall = Shape("box", 0.0, 0.0, yaw=math.pi / 4, length=1.0, width=0.2)
    pts = torch.tensor([[0.0, 0.0], [0.3, 0.3], [0.5, -0.5], [0.1, -0.25], [1.7, 0.0]])
    # the box's centre line runs along +45 deg; (0.5, -0.5) is 0.707 across it: 0.607 from the face
    assert free((wall,), 1.85, pts, 0.35).tolist() == [False, False, True, False, False]


# ---- the ROBOTIS stages: both engines beam by beam ------------------------------------------------------------

def _grazing(world, pose, t, reach, beams=24, margin=0.01, min_sin=0.2) -> torch.Tensor:
    """Beams that pass within `margin` of a circle's edge or a box's corner before they end (`reach` [N, beams],
    the longer engine's readings), or meet a box face at less than asin(min_sin) = 11.5 deg: pybullet may flip
    hit/miss there, or (its collision margin, ~1 mm across the face) read a shallow hit up to 1 cm along the beam."""
    ang = pose[:, 2:3] + beam_angles(beams, world.cfg["lidar"]["layout"])  # the world's layout (env.lidar.layout)
    ux, uy = torch.cos(ang), torch.sin(ang)
    mask = torch.zeros_like(ang, dtype=torch.bool)

    def near(px, py, r):
        fx, fy = px[:, None] - pose[:, 0:1], py[:, None] - pose[:, 1:2]
        along, perp = fx * ux + fy * uy, (fx * uy - fy * ux).abs()
        return (along > 0) & (along - r < reach + 0.02) & ((perp - r).abs() < margin)

    for s in world.shapes:
        xs, ys = [], []
        for ti in t.tolist():
            p = s.at(ti)
            xs.append(p.x), ys.append(p.y)
        if s.kind == "circle":
            mask |= near(torch.tensor(xs), torch.tensor(ys), s.radius)
        else:
            corners = [s.at(ti).corners() for ti in t.tolist()]
            for k in range(4):
                ax, ay = (torch.tensor([c[k][j] for c in corners])[:, None] for j in (0, 1))
                bx, by = (torch.tensor([c[(k + 1) % 4][j] for c in corners])[:, None] for j in (0, 1))
                mask |= near(ax[:, 0], ay[:, 0], 0.0)
                # the beam crossing face k at a shallow angle: p + d u = a + f (b - a), 0 <= f <= 1
                ex, ey = bx - ax, by - ay
                cross = ux * ey - uy * ex
                wx, wy = ax - pose[:, 0:1], ay - pose[:, 1:2]
                d, f = (wx * ey - wy * ex) / cross, (wx * uy - wy * ux) / cross
                shallow = cross.abs() < min_sin * torch.hypot(ex, ey)
                mask |= shallow & (d > 0) & (d < reach + 0.02) & (f > -0.05) & (f < 1.05)
    return mask


def _random_free_poses(world, n, steps, gen):
    """n poses >= the robot radius from every wall and obstacle at each pose's own time steps * dt."""
    poses, k = [], 0
    while sum(len(p) for p in poses) < n:
        xy = (torch.rand(4 * n, 2, generator=gen) * 2 - 1) * world.half
        ok = torch.zeros(len(xy), dtype=torch.bool)
        t = steps[k % len(steps)] * DT
        ok = free(world.shapes, world.half, xy, 0.12, t=t)
        yaw = (torch.rand(int(ok.sum()), 1, generator=gen) * 2 - 1) * math.pi
        poses.append(torch.cat([xy[ok], yaw], 1))
        k += 1
    return torch.cat(poses)[:n]


@pytest.mark.parametrize("n_stage, layout", [(1, "uniform"), (2, "uniform"), (3, "uniform"), (4, "uniform"),
                                             (2, "gazebo"), (4, "gazebo")])
def test_engines_agree_in_every_stage(n_stage, layout):
    n, cfg = 520, stage(n_stage)
    # pybullet's convex solids, whose collision margin the grazing rule allows for (the default mesh form is held
    # to every beam below, test_mesh_collision_agrees_on_every_beam)
    cfg.lidar.layout, cfg.pybullet.collision = layout, "convex"
    world = envs.World.from_cfg(cfg)
    gen = torch.Generator().manual_seed(11 + n_stage)
    step = int(torch.randint(0, 1000, (1,), generator=gen))  # one simulated time per stage, the same on both
    pose = _random_free_poses(world, n, [step], gen)
    steps = torch.full((n,), step)
    ranges = {}
    for backend in BACKENDS:
        env = envs.make(cfg, n, backend=backend)
        # both clocks at `step` (stage 4's obstacles run on the world clock, stage 3's on the episode's)
        ranges[backend] = env.reset_to(pose, torch.zeros(n, 2), steps=steps, world_steps=steps)["policy"][:, :24]
    keep = ~_grazing(world, pose, steps.float() * DT, torch.maximum(ranges["batched"], ranges["pybullet"]))
    diff = (ranges["batched"] - ranges["pybullet"]).abs()[keep]
    left_out = int((~keep).sum())
    print(f"stage {n_stage} at t = {step * DT:.1f} s: {diff.numel()} beams compared, {left_out} grazing left out, "
          f"max |batched - pybullet| = {diff.max() * 1000:.2f} mm")
    assert keep.float().mean() > 0.95 and diff.numel() >= 500 * 22
    assert diff.max() < 5e-3, f"engines differ by {diff.max():.4f} m"


def test_engines_agree_while_obstacles_move():
    """Stepping (not resetting): the moving bodies follow the same per-env clocks in both engines."""
    cfg = stage(4)
    cfg.pybullet.collision = "convex"  # the margin the grazing rule allows for; mesh: the test below
    n = 8
    world = envs.World.from_cfg(cfg)
    gen = torch.Generator().manual_seed(3)
    pose = _random_free_poses(world, n, [0], gen)
    out = {}
    for backend in BACKENDS:
        env = envs.make(cfg, n, backend=backend)
        env.reset_to(pose, torch.zeros(n, 2), steps=torch.arange(n) * 100, world_steps=torch.arange(n) * 100)
        stop = torch.tensor([[-1.0, 0.0]]).repeat(n, 1)  # stand still: only the obstacles move
        for _ in range(20):
            obs, *_ = env.step(stop)
        out[backend] = (obs["policy"][:, :24], env.sim_steps.clone(), env.pose.clone(), env.world_steps.clone())
    # the clocks advance together (an env that collides restarts its episode clock at 0 in both engines; stage 4's
    # obstacles run on the world clock, which no reset touches)
    assert torch.equal(out["batched"][1], out["pybullet"][1])
    assert torch.equal(out["batched"][3], torch.arange(n) * 100 + 20)
    assert torch.equal(out["pybullet"][3], out["batched"][3])
    assert torch.equal(out["batched"][2], out["pybullet"][2])
    keep = ~_grazing(world, out["batched"][2], out["batched"][3].float() * DT,
                     torch.maximum(out["batched"][0], out["pybullet"][0]))
    diff = (out["batched"][0] - out["pybullet"][0]).abs()[keep]
    assert diff.max() < 5e-3


@pytest.mark.parametrize("where", ["stage2", "stage4", "layouts", "stage2-gazebo"])
def test_mesh_collision_agrees_on_every_beam(where):
    """env.pybullet.collision = mesh: no collision margin, so no grazing rule but exact tangents (a beam within
    0.1 mm of a circle's edge or a box corner), and within 0.5 mm of the batched caster (a 256-gon's sagitta
    is 0.01 mm at r 0.15; oblique hits stretch it)."""
    n = 520
    gen = torch.Generator().manual_seed(21)
    if where == "layouts":  # each env's own random layout: the meshes built by createCollisionShape
        cfg = stage(1)
        env = {b: make_env(cfg, n, b, seed=5, **LAYOUT, **MESH) for b in BACKENDS}
        lay = env["batched"].layout
        cand = (torch.rand(n, 64, 2, generator=gen) * 2 - 1) * (1.85 - 0.12)
        ok = lay.free(torch.arange(n), cand, 0.12)
        xy = cand[torch.arange(n), ok.float().argmax(1)]
        pose, steps = torch.cat([xy, (torch.rand(n, 1, generator=gen) * 2 - 1) * math.pi], 1), torch.zeros(n)
        base = envs.World.from_cfg(cfg)
        worlds = [type(base)(base.name, base.half, base.walls, lay.shapes(i), base.goal_grid, base.cfg)
                  for i in range(n)]
        cut = [slice(i, i + 1) for i in range(n)]
    else:  # the world's own obstacles from the URDFs' meshes, moving ones at one random time (stage 4)
        cfg = stage(int(where[5]))
        cfg.lidar.layout = "gazebo" if where.endswith("gazebo") else "uniform"
        world = envs.World.from_cfg(cfg)
        step = int(torch.randint(0, 1000, (1,), generator=gen))
        pose, steps = _random_free_poses(world, n, [step], gen), torch.full((n,), step)
        env = {b: make_env(cfg, n, b, **MESH) for b in BACKENDS}
        worlds, cut = [world], [slice(0, n)]
    ranges = {b: e.reset_to(pose, torch.zeros(n, 2), steps=steps.long(), world_steps=steps.long())["policy"][:, :24]
              for b, e in env.items()}
    reach = torch.maximum(ranges["batched"], ranges["pybullet"])
    tangent = torch.cat([_grazing(w, pose[c], steps[c] * DT, reach[c], margin=1e-4, min_sin=0.0)
                         for w, c in zip(worlds, cut, strict=True)])
    diff = (ranges["batched"] - ranges["pybullet"]).abs()[~tangent]
    print(f"mesh collision, {where}: {diff.numel()} beams compared, {int(tangent.sum())} exact tangents left out, "
          f"max |batched - pybullet| = {diff.max() * 1000:.3f} mm")
    assert int(tangent.sum()) <= 10 and diff.max() < 5e-4


def test_stage_geometry_as_robotis_has_it():
    s3, s4 = envs.World.from_cfg(stage(3)), envs.World.from_cfg(stage(4))
    assert s3.half == pytest.approx(2.35) and len(s3.moving) == 4 and not s3.static
    # stage 3: the set turns a quarter in 10 s, (1, 1) -> (-1, 1)
    first = s3.moving[0].at(10.0)
    assert (first.x, first.y) == (pytest.approx(-1.0), pytest.approx(1.0))
    boxes = [s for s in s4.static if s.kind == "box"]
    assert len(boxes) == 7 and all((b.length, b.width) == (1.0, 0.15) for b in boxes)
    assert len(s4.moving) == 2 and len(s4.goal_grid) == 12


# ---- bad primitives --------------------------------------------------------------------------------------------

BAD_SHAPES = [
    ([{"kind": "circle", "x": 0.7, "y": 0.6, "radius": 0.15}], "env.obstacles.shapes[0]", "overlaps"),
    ([{"kind": "box", "x": 1.8, "y": 0.0, "length": 1.0, "width": 0.15}], "env.obstacles.shapes[0]",
     "leaves the arena"),
    ([{"kind": "circle", "x": 1.5, "y": 0.0, "radius": 0.15,
       "motion": {"type": "rotate", "center": [-0.5, 0.0], "period_s": 10}}], "env.obstacles.shapes[0]",
     "leaves the arena at t ="),
    ([{"kind": "circle", "x": 1.5, "y": 0.0, "radius": 0.1, "motion": {"type": "teleport"}}],
     "env.obstacles.shapes[0].motion.type = 'teleport'", "must be one of rotate, waypoints"),
    ([{"kind": "triangle", "x": 1.5, "y": 0.0}], "env.obstacles.shapes[0].kind = 'triangle'", "must be one of"),
    ([{"kind": "box", "x": 1.2, "y": 1.2, "length": 0.5, "width": 0.5, "yaw": 0.3},
      {"kind": "box", "x": 1.5, "y": 1.5, "length": 0.5, "width": 0.2}], "env.obstacles.shapes[1]", "overlaps"),
]


@pytest.mark.parametrize("shapes, key, why", BAD_SHAPES)
def test_bad_primitives_one_sentence(env_cfg, shapes, key, why):
    with pytest.raises(envs.ConfigError) as err:
        make_env(env_cfg, 1, **{"obstacles.shapes": shapes})
    msg = str(err.value)
    assert msg.startswith(key) and why in msg and "\n" not in msg


# ---- randomised layouts ------------------------------------------------------------------------------------

LAYOUT = {"layout.randomize": True}


def test_engines_agree_on_random_layouts():
    n, cfg = 520, stage(1)
    env = {b: make_env(cfg, n, b, seed=5, **LAYOUT) for b in BACKENDS}
    lay = env["batched"].layout
    assert [lay.shapes(i) for i in range(n)] == [env["pybullet"].layout.shapes(i) for i in range(n)]
    # one free pose per env, clear of the walls and of that env's own layout
    gen = torch.Generator().manual_seed(9)
    cand = (torch.rand(n, 64, 2, generator=gen) * 2 - 1) * (1.85 - 0.12)
    ok = lay.free(torch.arange(n), cand, 0.12)
    assert bool(ok.any(1).all())
    xy = cand[torch.arange(n), ok.float().argmax(1)]
    pose = torch.cat([xy, (torch.rand(n, 1, generator=gen) * 2 - 1) * math.pi], 1)
    ranges = {b: e.reset_to(pose, torch.zeros(n, 2))["policy"][:, :24] for b, e in env.items()}
    grazing = torch.zeros(n, 24, dtype=torch.bool)
    reach = torch.maximum(ranges["batched"], ranges["pybullet"])
    base = envs.World.from_cfg(cfg)
    for i in range(n):  # each env against its own layout
        world_i = type(base)(base.name, base.half, base.walls, lay.shapes(i), base.goal_grid, base.cfg)
        grazing[i] = _grazing(world_i, pose[i : i + 1], torch.zeros(1), reach[i : i + 1])[0]
    diff = (ranges["batched"] - ranges["pybullet"]).abs()[~grazing]
    print(f"random layouts: {diff.numel()} beams compared, {int(grazing.sum())} grazing left out, "
          f"max |batched - pybullet| = {diff.max() * 1000:.2f} mm")
    assert diff.numel() >= 500 * 22 and diff.max() < 5e-3


def test_layouts_are_seeded_per_stream_and_redrawn_per_episode():
    cfg = stage(1)
    a, b = make_env(cfg, 4, seed=2, **LAYOUT), make_env(cfg, 4, seed=2, **LAYOUT)
    held = make_env(cfg, 4, seed=2, **LAYOUT, **{"layout.stream": "heldout"})
    assert [a.layout.shapes(i) for i in range(4)] == [b.layout.shapes(i) for i in range(4)]
    assert all(a.layout.shapes(i) != held.layout.shapes(i) for i in range(4))
    first = a.layout.shapes(0)
    a._reset_envs(torch.tensor([0]), torch.tensor([True]))  # an episode ended at its goal: a new layout and goal
    assert a.layout.shapes(0) != first and a.layout.shapes(1) == b.layout.shapes(1)
    # counts in the configured ranges, every goal an env may get clear of its obstacles
    for i in range(4):
        kinds = [s.kind for s in a.layout.shapes(i)]
        assert 2 <= kinds.count("circle") <= 5 and kinds.count("box") <= 2
    goals = a.sample_goals(a.goal.clone())
    assert bool(a.layout.free(torch.arange(4), goals[:, None], 0.35).all())


def test_a_layout_range_without_room_is_refused(env_cfg):
    with pytest.raises(envs.ConfigError) as err:
        make_env(env_cfg, 1, **LAYOUT, **{"layout.circles.count": [12, 12], "layout.circles.radius": [0.4, 0.5]})
    msg = str(err.value)
    assert msg.startswith("env.layout.circles.count = [12, 12] is invalid: the layout ranges leave no free room")
