"""The report as an MLflow run named "report": its files as artifacts, its numbers as metrics."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from envs.config import to_dict
from pipeline.tracking import Tracker, flatten, git_commit, ui_hint


def numeric_leaves(data: dict[str, Any], prefix: str = "report") -> dict[str, float]:
    """metrics.json's numbers as flat MLflow metric names, e.g. report/ppo/origin/success_rate/..."""
    out: dict[str, float] = {}
    for k, v in data.items():
        name = f"{prefix}/{k}"
        if isinstance(v, dict):
            out.update(numeric_leaves(v, name))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[name] = float(v)
    return out


def log_report(cfg: DictConfig, out: Path, metrics: dict[str, Any]) -> dict[str, str]:
    """Start the run, log report.md, metrics.json and results/; its id and where the UI shows the experiment."""
    tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
    tracker.start(
        "report",
        {"stage": "report", "experiment": str(cfg.experiment_name), "git_commit": git_commit()},
        {f"report.{k}": v for k, v in sorted(flatten(to_dict(cfg.report)).items())},
        entry_point="python -m pipeline.report",
    )
    try:
        tracker.metrics(numeric_leaves(metrics), step=0)
        tracker.artifacts([out / "report.md", out / "metrics.json"])
        tracker.client.log_artifacts(tracker.run_id, str(out / "results"), artifact_path="results")
    except BaseException:
        tracker.finish("FAILED")
        raise
    tracker.finish("FINISHED")
    return {"mlflow_run_id": tracker.run_id, "mlflow_ui": ui_hint(cfg.tracking.uri, tracker.experiment_id)}
