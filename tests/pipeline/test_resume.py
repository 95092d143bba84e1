"""Resume (issue 35, high items 2, 3 and 5): a changed run is refused, a copied run dir is refused, and a run killed as
a checkpoint lands has the unkilled run's whole MLflow history once resumed."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mlflow.tracking import MlflowClient

from envs.config import ConfigError
from pipeline import checkpoint, train
from pipeline.runners.stage_logger import StageLogger
from pipeline.tracking import Tracker, flatten
from tests.pipeline.test_bad_input import composed, snapshot


def store(tmp: Path) -> MlflowClient:
    return MlflowClient(tracking_uri=f"sqlite:///{tmp / 'mlflow.db'}")


def history(tmp: Path, run_id: str) -> dict[str, list[tuple[int, float | None]]]:
    """Every metric of the run: its (step, value) entries in step order (Perf/*: wall-clock figures, steps only)."""
    client = store(tmp)
    out = {}
    for key in client.get_run(run_id).data.metrics:
        entries = sorted((m.step, m.value) for m in client.get_metric_history(run_id, key))
        out[key] = [(s, None if key.startswith("Perf/") else v) for s, v in entries]
    return out


class Killed(BaseException):
    """A SIGKILL, in process: nothing after it runs, not even the tracker's or the logger's final flush."""


def kill_as_the_first_checkpoint_lands(monkeypatch) -> None:
    real = checkpoint.write

    def write_then_die(state, path):
        real(state, path)
        raise Killed

    monkeypatch.setattr(checkpoint, "write", write_then_die)
    monkeypatch.setattr(Tracker, "finish", lambda self, status="FINISHED": None)
    monkeypatch.setattr(StageLogger, "close", lambda self: setattr(self, "sink", None))


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_a_kill_as_the_first_checkpoint_lands_loses_no_metric_and_doubles_none(tmp_path, monkeypatch, algo):
    def cfg(where: Path, *extra: str):
        where.mkdir(exist_ok=True)
        return composed(where, f"algo={algo}", "shaping=none", "tracking.model=none", *extra)

    whole = train.run(cfg(tmp_path / "whole"))
    want = history(tmp_path / "whole", whole["run_id"])
    assert any(k.startswith("Loss/") for k in want) and any(k.startswith("reward/") for k in want)
    assert want["Loss/learning_rate"][0][0] == 0  # the first iterations are the ones a kill here lost

    kill_as_the_first_checkpoint_lands(monkeypatch)
    with pytest.raises(Killed):
        train.run(cfg(tmp_path / "cut"))
    monkeypatch.undo()
    resumed = train.run(cfg(tmp_path / "cut", "resume=true"))
    assert resumed["run_id"] != whole["run_id"]
    assert history(tmp_path / "cut", resumed["run_id"]) == want
    # a finished run resumed (as after a kill past its final checkpoint): nothing logged again, final_* included
    train.run(cfg(tmp_path / "cut", "resume=true"))
    got = history(tmp_path / "cut", resumed["run_id"])
    assert got == want and all(len(got[f"train/{k}"]) == 1 for k in ("final_return_mean100", "final_goals_mean100"))


def stopped_after_first_checkpoint(tmp: Path, *extra: str) -> Path:
    """A PPO run stopped right after its first checkpoint (episode 4 of 12)."""
    def stop(episodes, policy, tracker):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train.run(composed(tmp, "algo=ppo", "tracking.model=none", *extra), on_checkpoint=stop)
    return next((tmp / "artifacts").rglob("checkpoint.pt")).parent


def test_resume_refuses_a_changed_config_and_accepts_a_grown_budget(tmp_path):
    run_dir = stopped_after_first_checkpoint(tmp_path, "train.precision=bf16")
    before = snapshot(tmp_path)
    for change, key in (("train.precision=fp32", "train.precision = 'fp32'"), ("shaping.eta=0.3", "shaping.eta = 0.3"),
                        ("env.max_episode_steps=41", "env.max_episode_steps = 41"),
                        ("train.episodes=8", "train.episodes = 8")):
        with pytest.raises(ConfigError) as err:
            train.run(composed(tmp_path, "algo=ppo", "tracking.model=none", "train.precision=bf16", "resume=true",
                               change))
        msg = str(err.value)
        assert msg.startswith(key) and "train.overwrite=true" in msg and "\n" not in msg, msg
        assert snapshot(tmp_path) == before  # no file and no MLflow run touched
    # the budget may grow: the run goes on in its MLflow run, and its params are its config.yaml
    grown = train.run(composed(tmp_path, "algo=ppo", "tracking.model=none", "train.precision=bf16", "resume=true",
                               "train.episodes=16"))
    assert grown["episodes"] == 16
    run = store(tmp_path).get_run(grown["run_id"])
    config = flatten(yaml.safe_load((run_dir / "config.yaml").read_text()))
    assert run.data.tags["train.episodes"] == "16" and config["train.episodes"] == 16
    shared = [k for k in run.data.params if k in config]
    assert len(shared) > 50 and {k: run.data.params[k] for k in shared} == {k: str(config[k]) for k in shared}
