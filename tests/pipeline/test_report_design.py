"""report.design: an exploratory report says why; a confirmatory one names its design commit, and the report checks
it against the git history and every run's MLflow record (a real store) before it writes anything. Its bad values
are rows of tests/pipeline/test_bad_input.py."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from mlflow.tracking import MlflowClient

from envs.config import ConfigError
from pipeline import report
from pipeline.report import design, markdown
from tests.pipeline.test_report import ROOT, fake_runs, make_cfg

DESIGN = ("report.design.kind=confirmatory", "report.design.commit=4a82455",
          "report.design.note=reports/confirm_ddpg/DESIGN.md")


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout.strip()


def tracked_runs(cfg, commit: str, start_ms: int) -> None:
    """fake_runs, each with a run.json naming a real MLflow run of tracking.uri, trained at `commit`, started at
    `start_ms` (ms since the epoch)."""
    fake_runs(cfg)
    client = MlflowClient(str(cfg.tracking.uri))
    experiment = client.create_experiment("design-test")
    for c in report.cells(cfg):
        run = client.create_run(experiment, start_time=start_ms, tags={"git_commit": commit})
        (c.run_dir / "run.json").write_text(json.dumps({"run_id": run.info.run_id, "run_dir": str(c.run_dir),
                                                         "seed": c.seed, "tracking_uri": "sqlite:///mlflow.db"}) + "\n")


def report_runs(cfg) -> list[str]:
    client = MlflowClient(str(cfg.tracking.uri))
    return [r.info.run_id for e in client.search_experiments() for r in client.search_runs([e.experiment_id])
            if r.data.tags.get("mlflow.runName") == "report"]


def test_an_exploratory_report_says_why_and_one_without_a_design_says_nothing(tmp_path):
    """The top of report.md and contrast.md, as their templates render report.design (its shared macro)."""
    macro = markdown._env().get_template("macros.md.j2").module.design
    assert str(macro(None)) == ""
    cfg = make_cfg(tmp_path, "report.design.kind=exploratory", "report.design.why='a second look at seeds 0-9'")
    said = str(macro(design.context(cfg, 3)))
    assert said.startswith("**Exploratory.**") and said.rstrip().endswith("a second look at seeds 0-9")
    for template in ("report.md.j2", "contrast.md.j2"):
        assert "{{ macros.design(design) }}" in (markdown.TEMPLATES / template).read_text().split("\n## ")[0]


def test_a_confirmatory_report_names_its_checked_design_commit(tmp_path):
    cfg = make_cfg(tmp_path, *DESIGN)
    tracked_runs(cfg, git("rev-parse", "HEAD"), int(time.time() * 1000))
    report.run(cfg)
    head = (tmp_path / "reports/report.md").read_text().split("## ")[0]
    assert "**Confirmatory study.**" in head and "commit `4a82455`" in head
    assert f"each\nof the {len(report.cells(cfg))} runs" in head


@pytest.mark.parametrize("case", ["before", "not_containing"])
def test_a_run_before_the_design_is_refused_naming_it_and_nothing_written(tmp_path, case):
    cfg = make_cfg(tmp_path, *DESIGN)
    made = int(git("show", "-s", "--format=%ct", "4a82455"))
    if case == "before":  # trained from code holding the design, but started a minute before it was committed
        tracked_runs(cfg, git("rev-parse", "HEAD"), 1000 * (made - 60))
        said = "started before the design commit"
    else:  # started later, but from the design commit's parent: code without the design
        tracked_runs(cfg, git("rev-parse", "4a82455^"), int(time.time() * 1000))
        said = "which does not contain the design commit"
    with pytest.raises(ConfigError, match="report.design.commit") as err:
        report.run(cfg)
    first = report.cells(cfg)[0]
    assert said in str(err.value) and f"{first.variant} seed {first.seed}" in str(err.value)
    assert not (tmp_path / "reports/report.md").exists() and report_runs(cfg) == []
