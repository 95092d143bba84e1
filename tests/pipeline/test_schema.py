"""envs/schema.yaml, the one declaration of every config leaf: every composed config's leaves are declared and in
range, a bad or undeclared one is one sentence, the memory estimate is its formula, and README's table is its output."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from envs import schema
from envs.config import CONF_DIR, ConfigError
from pipeline.params import recompose

ROOT = Path(__file__).resolve().parents[2]


def _names(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


COMPOSED = ([[f"experiment={e}", f"algo={a}"] for e in _names("experiment") for a in _names("algo")]
            + [[f"env={w}"] for w in _names("env")] + [[f"shaping={s}"] for s in _names("shaping")]
            + [[f"reward={r}"] for r in _names("reward")])


def test_every_leaf_of_every_composed_config_is_declared_and_in_range():
    """All experiments x algos, every world, shaping and reward: no leaf the schema does not declare (a new key,
    the ROS 2 ones included, cannot skip validation), none outside its declaration."""
    seen: set[str] = set()
    for overrides in COMPOSED:
        cfg = recompose(overrides)
        schema.check(cfg)  # raises on the first undeclared or out-of-range leaf
        seen |= {k for k, _ in schema.leaves(schema.to_dict(cfg))}
    assert len(COMPOSED) >= 70 and len(seen) >= 250
    # and every declaration is one some composed config has (no dead lines), patterns included; but the per-variant
    # seeds, which pipeline.adaptive sets at run time and no file in conf/ does
    unused = [d.key for d in schema.declarations() if not any(d.matches(k) for k in seen)]
    assert unused == ["report.variant_seeds.*"], unused


@pytest.mark.parametrize("override, message", [
    ("env.collision_range=0", "env.collision_range = 0 is invalid: must be a number in (0, 1]."),
    ("env.collision_range=100", "env.collision_range = 100 is invalid: must be a number in (0, 1]."),
    ("env.robot.radius=-0.1", "env.robot.radius = -0.1 is invalid: must be a number in (0, 1]."),
    ("env.goal.reach_distance=-0.2", "env.goal.reach_distance = -0.2 is invalid: must be a number in (0, 10]."),
    ("env.lidar.mount_offset=nan", "env.lidar.mount_offset = nan is invalid: must be a number in [-1, 1]."),
    ("env.lidar.height=nan", "env.lidar.height = nan is invalid: must be a number in [0, 10]."),
    ("report.verdict.margins.success_rate.delta=5",
     "report.verdict.margins.success_rate.delta = 5 is invalid: must be a number in (0, 1]."),
    ("env.lidar.beams=1000000", "env.lidar.beams = 1000000 is invalid: must be an integer in [1, 4096]."),
    ("env.pybullet.mesh_segments=100000000",
     "env.pybullet.mesh_segments = 100000000 is invalid: must be an integer in [3, 4096]."),
    ("evaluate.episodes=100000", "evaluate.episodes = 100000 is invalid: must be an integer in [1, 20000]."),
    ("train.num_envs=65536", "train.num_envs = 65536 is invalid: must be an integer in [1, 4096]."),
    ("train.episodes=1.5", "train.episodes = 1.5 is invalid: must be an integer in [1, 100000000] or null."),
    ("drive.goal=[a,b]", "drive.goal = ['a', 'b'] is invalid: must be a list of numbers or null."),
    ("train.progress=3", "train.progress = 3 is invalid: must be true or false."),
    ("tracking.uri=''", "tracking.uri = '' is invalid: must be a URI."),
    ("+train.speed=9", "train.speed = 9 is invalid: no lyapnav stage reads this key"),
])
def test_a_bad_or_undeclared_leaf_is_one_sentence(override, message):
    with pytest.raises(ConfigError) as err:
        schema.check(recompose([override]))
    assert str(err.value).startswith(message)


def test_declarations_parse_as_written():
    d = schema.parse("k", "float (0, 1] | null")
    assert (d.type, d.lo, d.hi, d.lo_open, d.hi_open, d.nullable) == ("float", 0.0, 1.0, True, False, True)
    assert d.ok(None) and d.ok(1) and d.ok(0.5) and not d.ok(0) and not d.ok(1.0001) and not d.ok(math.nan)
    assert not d.ok(True) and not d.ok("0.5")
    i = schema.parse("k", "int [0, 18446744073709551615]")  # an int bound is exact past 2^53
    assert i.ok(2**64 - 1) and not i.ok(2**64) and not i.ok(-1) and not i.ok(1.0)
    assert schema.parse("k", "one of a, b").ok("b") and not schema.parse("k", "one of a, b").ok("c")
    assert schema.parse("k", "list[int]").ok([1, 2]) and not schema.parse("k", "list[int]").ok([1, 2.5])
    assert schema.parse("a.*.c", "str").matches("a.x.c") and not schema.parse("a.*.c", "str").matches("a.x.y.c")
    with pytest.raises(ValueError, match="is no spec"):
        schema.parse("k", "integer from 1")


def test_the_memory_estimate_is_its_formula_and_refuses_past_the_machine():
    """By hand: 24 beams + 2 goal terms = 26 observation floats; a transition is 2 x 26 + 8 = 60 floats = 240 B.
    PPO's rollout: 16 envs x 257 steps x 240 B = 986,880 B. DDPG's replay buffer: 500,000 x 240 B = 120,000,000 B.
    The paper world's ray scratch: 8 arrays x 16 envs x 24 beams x (4 cylinders + 4 walls) x 4 B = 98,304 B."""
    ppo = schema.to_dict(recompose(["experiment=paper", "algo=ppo"]))
    ppo["algo"]["num_steps_per_env"] = 257
    assert schema.estimate(ppo) == {"train.num_envs": 986_880, "env.lidar.beams": 98_304}
    ddpg = schema.to_dict(recompose(["experiment=paper", "algo=ddpg"]))
    assert schema.estimate(ddpg)["algo.algorithm.buffer_size"] == 120_000_000
    schema.check_memory(ddpg, limit=2**30)
    with pytest.raises(ConfigError, match=r"^algo.algorithm.buffer_size = 500000 is invalid: the run would need "
                                          r"about 0.1 GiB .* more than this machine's 0.1 GiB"):
        schema.check_memory(ddpg, limit=100_000_000)


def test_the_readme_table_is_the_schemas_output():
    readme = (ROOT / "README.md").read_text()
    assert schema.table() in readme
