"""The evaluate stage: its outputs on a pipeline-trained run, determinism, and a run dir with no policy."""

from __future__ import annotations

import json

import torch
from test_dvc import CELLS, smoke_pipeline  # noqa: F401  (the session fixture: a repo the pipeline ran in)

import envs
from pipeline.evaluate import metrics, rollout
from tests.conftest import stage_cli

KEYS = {
    "eval/success_rate",
    "eval/collision_rate",
    "eval/timeout_rate",
    "eval/spl",
    "eval/time_to_goal_s",
    "eval/return_mean",
    "eval/return_min",
    "eval/return_max",
    "eval/episodes",
}


def test_eval_json_holds_every_metric_as_strict_json(smoke_pipeline):  # noqa: F811
    for cell in CELLS:
        out = smoke_pipeline / "artifacts/eval/tiny" / cell
        doc = json.loads(
            (out / "eval.json").read_text(),
            parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(f"{c} in eval.json")),
        )
        assert KEYS <= set(doc) and doc["eval/episodes"] == 8 and doc["backend"] == "pybullet"
        # rates add up: every single-goal episode ends in exactly one way
        assert (
            abs(doc["eval/success_rate"] + doc["eval/collision_rate"] + doc["eval/timeout_rate"] - 1) < 1e-6
        )
        assert (out / "trajectories.png").stat().st_size > 0


def test_same_policy_same_episodes_same_metrics(smoke_pipeline):  # noqa: F811
    policy = torch.jit.load(str(smoke_pipeline / "artifacts/runs/tiny" / CELLS[0] / "policy.pt"))
    cfg = envs.load_env_cfg()
    cfg.max_episode_steps = 30
    first, second = (metrics(rollout(policy, cfg, 4, seed=100000)[0], 0.2, 0.2) for _ in range(2))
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
