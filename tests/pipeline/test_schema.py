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
    # and a plugin algorithm's own declarations (algo.declare), which no shipped algorithm needs
    assert unused == ["algo.declare", "report.variant_seeds.*"], unused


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


# --- a plugin algorithm's own keys (algo.declare) -------------------------------------------------------------------

def _ddpg_with(**algorithm) -> dict:
    doc = schema.to_dict(recompose(["algo=ddpg"]))
    doc["algo"]["algorithm"].update(algorithm)
    return doc


def test_a_plugins_own_key_is_checked_by_the_spec_its_config_declares():
    with pytest.raises(ConfigError, match=r"^algo.algorithm.std = 0.2 is invalid: no lyapnav stage reads this key"):
        schema.check(_ddpg_with(std=0.2))  # undeclared: refused, as any other key
    doc = _ddpg_with(std=0.2)
    doc["algo"]["declare"] = {"algorithm": {"std": "float [0, 10]"}}
    schema.check(doc)
    doc["algo"]["algorithm"]["std"] = 20
    with pytest.raises(ConfigError) as err:
        schema.check(doc)
    assert str(err.value) == "algo.algorithm.std = 20 is invalid: must be a number in [0, 10]."


@pytest.mark.parametrize("declare, message", [
    ({"algorithm": {"gamma": "float [0, 5]"}},
     "algo.declare.algorithm.gamma = 'float [0, 5]' is invalid: may declare only keys schema.yaml does not "
     "(algo.algorithm.gamma is declared there: must be a number in [0, 1])."),
    ({"algorithm": {"std": "a small number"}},
     "algo.declare.algorithm.std = 'a small number' is invalid: must be a spec of schema.yaml's grammar"),
    ("std", "algo.declare = 'std' is invalid: must be a mapping of the algorithm's own keys"),
])
def test_a_plugin_declaration_cannot_widen_a_shared_key_or_be_no_spec(declare, message):
    doc = _ddpg_with(std=0.2)
    doc["algo"]["declare"] = declare
    with pytest.raises(ConfigError) as err:
        schema.check(doc)
    assert str(err.value).startswith(message)


# --- the files a stage reads back (envs/files.yaml) ---------------------------------------------------------------

def _eval_doc() -> dict:
    entry = {"episode_seed": 100000, "random_start": False, "world": "turtlebot3_stage2", "pybullet_collision": "mesh",
             "successes": 191, "collisions": 9, "timeouts": 0, "episodes": 200, "success_rate": 0.955,
             "collision_rate": 0.045, "timeout_rate": 0.0, "spl": 0.8, "time_to_goal_s": 9.0, "return_mean": 1.0,
             "return_min": 0.0, "return_max": 2.0}
    return {"run_dir": "artifacts/runs/paper/ppo-none/s0", "algo": "ppo", "shaping": "none", "seed": 0,
            "backend": "pybullet", "engine": "env", "world": "turtlebot3_stage2",
            "starts": {"origin": entry, "random.turtlebot3_stage4": {**entry, "random_start": True}}}


def _run_doc() -> dict:
    return {"run_id": "abc", "run_dir": "artifacts/runs/paper/ppo-none/s0", "seed": 0,
            "tracking_uri": "sqlite:///mlflow.db", "finished": {"episodes": 1000, "env_steps": 300000},
            "machine": {"cpu": "AMD EPYC", "isa": "AVX2", "blas": "MKL 2024.2", "torch": "2.13.0+cpu"}}


def _set(doc: dict, path: tuple, value) -> dict:
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


@pytest.mark.parametrize("name, make, path, value, says", [
    ("eval.json", _eval_doc, ("starts", "origin", "successes"), 191.0,
     "has starts.origin.successes = 191.0, which must be an integer in [0, inf)"),
    ("eval.json", _eval_doc, ("starts", "random.turtlebot3_stage4", "success_rate"), 7.5,  # a start mode named a.b
     "has starts.random.turtlebot3_stage4.success_rate = 7.5, which must be a number in [0, 1]"),
    ("eval.json", _eval_doc, ("starts", "origin", "episodes"), KeyError,
     "lacks the field starts.origin.episodes (an integer in [1, inf))"),
    ("eval.json", _eval_doc, ("starts", "origin", "mystery"), 1, "has a field 'starts.origin.mystery' that no eval.json"),
    ("eval.json", _eval_doc, ("starts",), [1, 2], "has starts = [1, 2], which must be a mapping of its fields"),
    ("eval.json", _eval_doc, ("seed",), "0", "has seed = '0', which must be an integer"),
    ("run.json", _run_doc, ("run_dir",), KeyError, "lacks the field run_dir (a path)"),
    ("run.json", _run_doc, ("finished", "episodes"), -1, "has finished.episodes = -1, which must be an integer"),
    ("run.json", _run_doc, ("run_id",), 7, "has run_id = 7, which must be a string or null"),
])
def test_a_file_off_its_declaration_is_one_sentence_naming_the_field(name, make, path, value, says):
    doc = make()
    schema.check_file(name, doc, "k", "v", "f", "redo it")  # as written: passes
    with pytest.raises(ConfigError) as err:
        schema.check_file(name, _set(doc, path, value), "k", "v", "f", "redo it")
    text = str(err.value)
    assert text.startswith(f"k = 'v' is invalid: f {says}") and text.endswith("; redo it.") and "\n" not in text


def test_a_run_json_without_finished_passes_and_a_list_does_not():
    doc = _run_doc()
    del doc["finished"]  # a run still training: every field below `finished` may be null, so it may be missing
    schema.check_file("run.json", doc, "k", "v", "f", "redo it")
    del doc["machine"]  # written before the machine was recorded
    schema.check_file("run.json", doc, "k", "v", "f", "redo it")
    with pytest.raises(ConfigError, match=r"^k = 'v' is invalid: f is not the JSON object lyapnav writes as run.json "
                                          r"\(a list\); redo it.$"):
        schema.check_file("run.json", [1, 2], "k", "v", "f", "redo it")


ROW = {"episode": "3", "env_steps": "40", "return": "-1.5", "length": "10", "goals": "0", "collision": "1",
       "wall_time": "0.25"}


@pytest.mark.parametrize("change, says", [
    ({"episode": "3.0"}, "has episode = '3.0', which must be an integer in [0, inf)"),
    ({"return": "nan"}, "has return = 'nan', which must be a number"),
    ({"collision": "2"}, "has collision = '2', which must be an integer in [0, 1]"),
    ({None: ["x"]}, "has a row with more fields than its header"),
    ({"wall_time": None}, "has a row with fewer fields than its header"),
    ({"speed": "1"}, "has a column 'speed' that no episodes.csv lyapnav writes has"),
])
def test_a_csv_row_is_read_as_its_declared_types_or_refused(change, says):
    assert schema.check_row("episodes.csv", ROW, "k", "v", "f:5", "redo it") == {
        "episode": 3, "env_steps": 40, "return": -1.5, "length": 10, "goals": 0, "collision": 1, "wall_time": 0.25}
    with pytest.raises(ConfigError) as err:
        schema.check_row("episodes.csv", {**ROW, **change}, "k", "v", "f:5", "redo it")
    assert str(err.value).startswith(f"k = 'v' is invalid: f:5 {says}") and str(err.value).endswith("redo it.")


def test_every_committed_seeds_csv_row_is_within_its_declaration():
    import csv

    files = sorted(ROOT.glob("reports/**/results/seeds.csv"))
    assert len(files) >= 8
    for path in files:
        with open(path) as fh:
            rows = [schema.check_row("seeds.csv", r, "report", path, f"{path}:{i}", "x")
                    for i, r in enumerate(csv.DictReader(fh), start=2)]
        assert rows and all(r["arm"] or r["shaping"] for r in rows)
