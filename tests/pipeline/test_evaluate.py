"""The evaluate stage: its outputs on a pipeline-trained run, determinism, and a run dir with no policy."""

from __future__ import annotations

import json

import pytest
import torch
from test_dvc import CELLS, smoke_pipeline  # noqa: F401  (the session fixture: a repo the pipeline ran in)

import envs
from pipeline.evaluate import metrics, rollout
from tests.conftest import stage_cli

# one worker under pytest-xdist runs the session's DVC smoke pipeline for these three files (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("smoke_pipeline")

KEYS = {
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "spl",
    "time_to_goal_s",
    "return_mean",
    "return_min",
    "return_max",
    "episodes",
    "successes",
    "collisions",
    "timeouts",
    "episode_seed",
    "random_start",
}


def test_eval_json_holds_every_start_mode_as_strict_json(smoke_pipeline):  # noqa: F811
    for cell in CELLS:
        out = smoke_pipeline / "artifacts/eval/tiny" / cell
        doc = json.loads(
            (out / "eval.json").read_text(),
            parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(f"{c} in eval.json")),
        )
        assert doc["backend"] == "pybullet" and set(doc["starts"]) == {"origin", "random"}
        for name, m in doc["starts"].items():
            assert KEYS <= set(m) and m["episodes"] == 8 and m["random_start"] == (name == "random")
            assert m["pybullet_collision"] == "mesh"  # the default collision form, recorded for pooled reports
            # counts add up: every single-goal episode ends in exactly one way; each rate is its count / episodes
            assert m["successes"] + m["collisions"] + m["timeouts"] == m["episodes"]
            assert m["success_rate"] == m["successes"] / 8 and m["timeout_rate"] == m["timeouts"] / 8
            assert (out / f"trajectories_{name}.png").stat().st_size > 0
        # the two modes draw their episodes from different seeds
        assert doc["starts"]["origin"]["episode_seed"] != doc["starts"]["random"]["episode_seed"]


def test_every_file_the_pipeline_wrote_is_within_its_declaration(smoke_pipeline):  # noqa: F811
    """eval.json, run.json and episodes.csv as the stages wrote them pass envs/files.yaml: the declaration is of the
    files lyapnav writes, not of hand-made ones."""
    import csv

    from envs.schema import check_file, check_row

    for cell in CELLS:
        for name, path in (("eval.json", smoke_pipeline / "artifacts/eval/tiny" / cell / "eval.json"),
                           ("run.json", smoke_pipeline / "artifacts/runs/tiny" / cell / "run.json")):
            check_file(name, json.loads(path.read_text()), "k", "v", path, "x")
        with open(smoke_pipeline / "artifacts/runs/tiny" / cell / "episodes.csv") as fh:
            rows = [check_row("episodes.csv", r, "k", "v", "f", "x") for r in csv.DictReader(fh)]
        assert rows and [r["episode"] for r in rows] == list(range(len(rows)))


def test_random_starts_are_free_poses_away_from_the_goal():
    """rollout(random_start=True) starts at varied free poses, each goal off the start's 1 m box."""
    from pipeline.evaluate import rollout

    cfg = envs.load_env_cfg()
    cfg.max_episode_steps = 1
    idle = torch.jit.script(_Idle())
    r, paths = rollout(idle, cfg, 64, seed=300000, backend="batched", random_start=True)
    start = paths[0]
    assert len({tuple(p) for p in start.tolist()}) > 50  # not all at the origin
    world = envs.World.from_cfg(cfg)
    clearance = cfg.robot.spawn_clearance
    for c in world.cylinders:
        assert bool((torch.hypot(start[:, 0] - c.x, start[:, 1] - c.y) >= c.r + clearance - 1e-6).all())
    assert bool((start.abs() <= world.half - clearance + 1e-6).all())
    # ROBOTIS's respawn rule relative to the start: never within |dx| < 1 and |dy| < 1
    near = ((r["goals"] - start).abs() < cfg.goal.min_separation - 1e-6).all(1)
    assert not bool(near.any())
    # origin mode: every start is the ROBOTIS spawn
    r0, paths0 = rollout(idle, cfg, 16, seed=100000, backend="batched", random_start=False)
    assert bool((paths0[0] == 0).all())


class _Idle(torch.nn.Module):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], 2)


def test_same_policy_same_episodes_same_metrics(smoke_pipeline):  # noqa: F811
    policy = torch.jit.load(str(smoke_pipeline / "artifacts/runs/tiny" / CELLS[0] / "policy.pt"))
    cfg = envs.load_env_cfg()
    cfg.max_episode_steps = 30
    for random_start in (False, True):
        first, second = (
            metrics(rollout(policy, cfg, 4, seed=100000, random_start=random_start)[0], 0.2, 0.2)
            for _ in range(2)
        )
        assert first == second


def test_run_dir_without_policy_is_one_sentence_and_writes_nothing(tmp_path):
    empty = tmp_path / "runs" / "ppo-none-s0"
    empty.mkdir(parents=True)
    proc = stage_cli("pipeline.evaluate", tmp_path, "experiment=smoke", f"evaluate.run_dir={empty}",
                     f"artifacts_dir={tmp_path / 'artifacts'}", f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
                     timeout=120)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert (
        len(lines) == 1 and f"evaluate.run_dir = '{empty}' is invalid: it holds no trained policy" in lines[0]
    )
    assert not (tmp_path / "artifacts").exists() and not (tmp_path / "mlflow.db").exists()


def _compose(tmp_path, *overrides):
    from hydra import compose, initialize_config_dir

    from envs.config import CONF_DIR

    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return compose("config", [f"artifacts_dir={tmp_path / 'artifacts'}",
                                  f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}", *overrides])


def test_evaluation_in_worlds_never_trained_in(smoke_pipeline, tmp_path):  # noqa: F811
    """evaluate.worlds: every start mode in every listed world, as groups <start>.<world>, one file each."""
    from pipeline import evaluate

    import shutil

    # the trained policy alone (no run.json): this evaluation logs into no MLflow run of the shared pipeline
    run = tmp_path / "artifacts" / "runs" / "ddpg-none"
    run.mkdir(parents=True)
    shutil.copyfile(smoke_pipeline / "artifacts/runs/tiny" / CELLS[0] / "policy.pt", run / "policy.pt")
    out = tmp_path / "artifacts" / "eval"
    cfg = _compose(tmp_path, "experiment=smoke", f"evaluate.run_dir={run}", f"evaluate.out_dir={out}",
                   "evaluate.episodes=4", "evaluate.trajectories=2", "evaluate.backend=batched",
                   "evaluate.worlds=[turtlebot3_stage3,turtlebot3_stage4]")
    result = evaluate.run(cfg)
    doc = json.loads((out / "eval.json").read_text())
    groups = {"origin", "random"} | {f"{s}.turtlebot3_stage{n}" for s in ("origin", "random") for n in (3, 4)}
    assert set(doc["starts"]) == groups and doc["world"] == "turtlebot3_stage2"
    assert doc["starts"]["random.turtlebot3_stage4"]["world"] == "turtlebot3_stage4"
    for g in groups:
        assert (out / f"trajectories_{g}.png").stat().st_size > 0
        assert f"eval/{g}/success_rate" in result
    # a stage-4 episode is a stage-4 episode: the same seed in the world alone gives the same numbers
    policy = torch.jit.load(str(run / "policy.pt"))
    alone = metrics(rollout(policy, evaluate.world_cfg(cfg, "turtlebot3_stage4"), 4, seed=100000,
                            backend="batched")[0], 0.2, 0.2)
    assert alone["eval/success_rate"] == doc["starts"]["origin.turtlebot3_stage4"]["success_rate"]
    assert alone["eval/return_mean"] == pytest.approx(doc["starts"]["origin.turtlebot3_stage4"]["return_mean"])


@pytest.mark.parametrize("worlds, message", [
    ("[stage9]", "evaluate.worlds = 'stage9' is invalid: must be heldout or one of randomized, turtlebot3_stage1"),
    ("[heldout]", "evaluate.worlds = 'heldout' is invalid: heldout needs a train world with random layouts"),
])
def test_bad_worlds_are_one_sentence(tmp_path, worlds, message):
    from pipeline import evaluate

    cfg = _compose(tmp_path, "experiment=smoke", f"evaluate.worlds={worlds}")
    with pytest.raises(envs.ConfigError) as err:
        evaluate._worlds(cfg)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


class _Straight(torch.nn.Module):
    """Full speed ahead, no turning: into the arena wall (or, by chance, a goal)."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.ones(obs.shape[0], 2) * torch.tensor([1.0, 0.0])


class _ToGoal(torch.nn.Module):
    """Turn to the goal, then drive to it: in the obstacle-free stage 1 every episode reaches its goal."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        heading = obs[:, 24]  # after the 24 LiDAR beams: goal heading, goal distance
        v = torch.where(heading.abs() < 0.3, 1.0, -1.0)  # -1: v_min = 0, turn in place
        return torch.stack([v, (2.0 * heading).clamp(-1.0, 1.0)], 1)


def test_failures_figure_exactly_when_an_episode_failed(tmp_path):
    """failures_<start>.png beside trajectories_<start>.png where an episode failed, and only there: a second
    evaluation without failures removes the first one's."""
    from pipeline import evaluate

    run, out = tmp_path / "artifacts" / "runs" / "ppo-none", tmp_path / "artifacts" / "eval"
    run.mkdir(parents=True)
    # 120 steps: time for _ToGoal from a random start (smoke's 40 are not), and for _Straight to hit a wall
    cfg = _compose(tmp_path, "experiment=smoke", "env=turtlebot3_stage1", "env.max_episode_steps=120",
                   f"evaluate.run_dir={run}", f"evaluate.out_dir={out}", "evaluate.episodes=4",
                   "evaluate.trajectories=2", "evaluate.backend=batched")
    for policy, fails in ((_Straight(), True), (_ToGoal(), False)):
        torch.jit.save(torch.jit.script(policy), str(run / "policy.pt"))
        evaluate.run(cfg)
        doc = json.loads((out / "eval.json").read_text())
        for start, m in doc["starts"].items():
            assert (m["success_rate"] < 1) == fails  # the policies do what they are here for
            assert (out / f"trajectories_{start}.png").stat().st_size > 0
            assert (out / f"failures_{start}.png").is_file() == fails


def test_eval_engines_benchmark_times_every_engine_on_the_stages_episodes(smoke_pipeline, capsys):  # noqa: F811
    # benchmarks/eval_engines.py on one smoke run: each (engine, start mode) once, and mesh against itself agrees
    from benchmarks import eval_engines

    run_dir = smoke_pipeline / "artifacts/runs/tiny" / CELLS[0]
    eval_engines.main(["--run-dirs", str(run_dir), "--repeats", "1", "--episodes", "6"])
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| pybullet")
            or line.startswith("| batched")]
    assert [(r[0], r[1]) for r in rows] == [(f"| {e}", s) for s in ("origin", "random")
                                          for e in ("pybullet convex", "pybullet mesh", "batched")]
    assert all(float(r[2]) >= 0 for r in rows) and float(rows[0][2]) > 0  # pybullet convex: a measurable time
    assert {(r[4], r[5]) for r in rows if r[0] == "| pybullet mesh"} == {("6 / 6", "6 / 6 |")}
