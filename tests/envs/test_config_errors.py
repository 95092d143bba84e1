"""Bad config: one clear sentence naming the key, the value and what is allowed; nothing written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

import envs
from tests.conftest import make_env

ROOT = Path(__file__).resolve().parents[2]

BAD = [
    ({"lidar.beams": 0}, "env.lidar.beams = 0 is invalid: must be an integer > 0"),
    ({"lidar.beams": -3}, "env.lidar.beams = -3"),
    # YAML's true is an int to Python: refused where a count is asked for
    ({"lidar.beams": True}, "env.lidar.beams = True is invalid: must be an integer > 0"),
    ({"max_episode_steps": True}, "env.max_episode_steps = True is invalid: must be an integer > 0"),
    ({"lidar.range_min": 4.0}, "env.lidar.range_min = 4.0 is invalid: must be below env.lidar.range_max"),
    ({"obstacles.positions": [[0.6, 0.6], [1.8, 0.0]]}, "env.obstacles.positions[1] = [1.8, 0.0] is invalid"),
    ({"reward.terms.goal.fn": "bonus"}, "env.reward.terms.goal.fn = 'bonus' is invalid: must be one of"),
    ({"lidar.layout": "fan"}, "env.lidar.layout = 'fan' is invalid: must be one of uniform, gazebo"),
    ({"lidar.layout": "gazebo", "lidar.beams": 1}, "env.lidar.beams = 1 is invalid: must be >= 2 with"),
    ({"goal.on_reach": "stop"}, "env.goal.on_reach = 'stop' is invalid: must be one of respawn, end"),
    ({"goal.on_failure": True}, "env.goal.on_failure = True is invalid: must be one of keep, new"),
    ({"obstacles.shapes": [{"kind": "circle", "x": 1.0, "y": 0.0, "radius": 0.1,
                            "motion": {"type": "rotate", "period_s": 40, "clock": "wall"}}]},
     "env.obstacles.shapes[0].motion.clock = 'wall' is invalid: must be one of episode, world"),
]


@pytest.mark.parametrize("overrides, message", BAD)
def test_bad_env_config(env_cfg, overrides, message):
    with pytest.raises(envs.ConfigError) as err:
        make_env(env_cfg, 1, **overrides)
    assert message in str(err.value)
    assert str(err.value).count("\n") == 0


def test_a_spawn_an_obstacle_covers_is_refused_and_one_clear_of_it_collides_not_at_its_first_step(env_cfg):
    """By hand: a cylinder of radius 0.15 centred 0.27 m from the spawn has its surface 0.12 m away, under the 0.13 m
    collision range: every episode would end at its first step (issue 35: 12 one-step collisions). 0.29 m leaves
    0.14 m: accepted, and the first step's scan reads that 0.14 m, no collision."""
    covered = [[0.27, 0.0], [0.6, 0.6], [-0.6, -0.6], [0.6, -0.6]]
    with pytest.raises(envs.ConfigError) as err:
        make_env(env_cfg, 1, **{"obstacles.positions": covered})
    assert str(err.value).startswith("env.robot.spawn = [0.0, 0.0, 0.0] is invalid: must lie at least 0.13 m")
    env = make_env(env_cfg, 1, **{"obstacles.positions": [[0.29, 0.0], *covered[1:]], "lidar.noise_std": 0.0})
    env.reset()
    assert float(env.ranges.min()) == pytest.approx(0.14, abs=2e-3)
    _, _, dones, extras = env.step(torch.zeros(1, 2))
    assert not bool(env.ranges.amin(1)[0] < env.collision_range)


def test_bad_backend_and_num_envs(env_cfg):
    with pytest.raises(envs.ConfigError, match=r"backend = 'gazebo' is invalid: must be one of batched, pybullet"):
        envs.make(env_cfg, 1, backend="gazebo")
    for n in (0, -2, True):
        with pytest.raises(envs.ConfigError, match=rf"num_envs = {n} is invalid: must be an integer > 0"):
            envs.make(env_cfg, n)


def _build_world(tmp_path, *overrides):
    """`python -m pipeline.build_world <overrides>` in tmp_path, a process of its own."""
    out = tmp_path / "world"
    fig = tmp_path / "fig" / "world.png"
    cmd = [sys.executable, "-m", "pipeline.build_world", f"build_world.out_dir={out}", f"build_world.figure={fig}"]
    proc = subprocess.run(cmd + [w for o in overrides for w in o.split(" ")], cwd=tmp_path, capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    return proc, out, fig


BAD_WORLDS = [("env.lidar.beams=0", "env.lidar.beams"),
              ("env.obstacles.positions=[[2.0,0.0]]", "env.obstacles.positions[0]"),
              ("env.obstacles.shapes=[{kind:circle,x:0.7,y:0.6,radius:0.15}]", "env.obstacles.shapes[0]"),
              ("env.obstacles.shapes=[{kind:circle,x:1.0,y:0.0,radius:0.1,motion:{type:teleport}}]",
               "env.obstacles.shapes[0].motion.type"),
              ("env=turtlebot3_stage4 env.robot.randomize_spawn=true env.robot.spawn_clearance=2.0",
               "env.robot.spawn_clearance"),
              ("env.pybullet.collision=sphere", "env.pybullet.collision")]


@pytest.mark.parametrize("override, key", BAD_WORLDS)
def test_build_world_rejects_bad_config_and_writes_nothing(tmp_path, capsys, override, key):
    # the stage in-process through run_stage, its exit path (composed as Hydra's main would: the command line
    # itself is tested once below): exit 2, one line naming the key, nothing written
    from hydra import compose, initialize_config_dir

    from pipeline import build_world
    from pipeline.cli import run_stage

    out, fig = tmp_path / "world", tmp_path / "fig" / "world.png"
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"build_world.out_dir={out}", f"build_world.figure={fig}",
                                           *override.split(" ")])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        run_stage(build_world.run, cfg)
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and key in lines[0], err
    assert not out.exists() and not fig.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_build_world_command_line_refuses_an_unknown_world_in_one_line(tmp_path):
    # the command line a user types, in its own process (Hydra's own composition error, turned into one line)
    proc, out, fig = _build_world(tmp_path, "env=stage9")
    assert proc.returncode == 2
    # one line from us (pybullet's C library prints its build time on import, outside our control)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("pybullet build time")]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "env" in lines[0], proc.stderr
    assert not out.exists() and not fig.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_build_world_writes_world(tmp_path):
    proc, out, fig = _build_world(tmp_path)
    assert proc.returncode == 0, proc.stderr
    # obstacles.obj: the obstacles' collision mesh (env.pybullet.collision = mesh, the default)
    assert {p.name for p in out.iterdir()} == {"walls.urdf", "walls.obj", "obstacles.urdf", "obstacles.obj", "goal.urdf",
                                               "robot.urdf", "world.json"}
    assert fig.stat().st_size > 20_000
    import json

    doc = json.loads((out / "world.json").read_text())
    assert len(doc["cylinders"]) == 4 and doc["half"] == pytest.approx(1.85)
    assert len(doc["goal_grid"]) == len(envs.World.from_cfg(envs.load_env_cfg()).goal_grid)


@pytest.mark.parametrize("overrides, message", [
    ({"pybullet.collision": "sphere"}, "env.pybullet.collision = 'sphere' is invalid: must be one of convex, mesh"),
    ({"pybullet.mesh_segments": 4}, "env.pybullet.mesh_segments = 4 is invalid: must be an integer >= 8"),
])
def test_bad_pybullet_collision(env_cfg, overrides, message):
    with pytest.raises(envs.ConfigError) as err:
        make_env(env_cfg, 1, "pybullet", **overrides)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_build_world_writes_the_meshes_the_urdfs_name(tmp_path):
    # env.pybullet.collision = mesh: obstacles.obj for the static primitives, moving_<k>.obj for each moving one
    from envs.urdf import side_mesh, write_urdfs

    cfg = envs.load_env_cfg("turtlebot3_stage4")
    cfg.pybullet.collision = "mesh"
    world = envs.World.from_cfg(cfg)
    paths = write_urdfs(world, tmp_path)
    assert {"obstacles.obj", "moving_0.obj", "moving_1.obj"} <= set(paths)
    assert 'filename="obstacles.obj"' in paths["obstacles.urdf"].read_text()
    # 7 boxes of 4 side quads: 8 triangles each; the two cylinders: 256 sides, 2 triangles a side
    v, t = side_mesh(world.static, 256)
    assert v.shape == (7 * 8, 3) and t.shape == (7 * 8, 3)
    assert paths["obstacles.obj"].read_text().count("\nf ") == 7 * 8
    assert paths["moving_0.obj"].read_text().count("\nf ") == 2 * 256
