"""What kind of study a report is, stated at its top and checked: report.design (conf/report/default.yaml).

- kind null: the report says nothing about it.
- exploratory: `why` says why its verdicts are not confirmatory, e.g. a second look at seeds already tested
  without spending error for it (reports/pooled/).
- confirmatory: its design (config, seeds, alpha, sizing) was committed before any of its runs, in `commit`, with
  its design note `note` (a file in that commit; reports/confirm_ddpg/DESIGN.md). The report does not take this on
  trust. It checks, from the repository's git history and the MLflow store, that the note is in the commit, and
  that every cell's train run was trained from code that contains the commit (the run's git_commit tag) and
  started after the commit was made. The report states that the check passed, not the times, so its bytes do not
  depend on when its runs ran.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from envs.config import ConfigError, require
from pipeline.cells import Cell
from pipeline.resume import read_run

ROOT = Path(__file__).resolve().parents[2]
KINDS = (None, "confirmatory", "exploratory")
COMMIT = re.compile(r"[0-9a-f]{7,40}")


@dataclass(frozen=True)
class Commit:
    """A design commit resolved in the repository's history."""

    sha: str
    time: int
    """Its committer time, seconds since the epoch."""


def _git(*args: str) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=20)
    except OSError as err:  # no git on this machine
        return subprocess.CompletedProcess(["git", *args], 127, "", str(err))


def validate(cfg: DictConfig) -> Commit | None:
    """report.design's keys, and for a confirmatory design its commit and note in the git history; returns the
    resolved commit (None unless confirmatory)."""
    d = cfg.report.design
    kind = d.kind
    require(kind in KINDS, "report.design.kind", kind, "must be null, confirmatory or exploratory")
    if kind == "exploratory":
        require(isinstance(d.why, str) and d.why.strip() != "", "report.design.why", d.why,
                "must say why the report is exploratory (a non-empty text)")
    if kind != "confirmatory":
        return None
    require(isinstance(d.commit, str) and COMMIT.fullmatch(d.commit) is not None, "report.design.commit", d.commit,
            "must be the git commit that fixed the design, 7 to 40 lowercase hex digits as a string (quoted in YAML)")
    require(isinstance(d.note, str) and d.note.strip() != "", "report.design.note", d.note,
            "must name the design note, a file of the repository in that commit (e.g. reports/<name>/DESIGN.md)")
    shown = _git("show", "-s", "--format=%H %ct", f"{d.commit}^{{commit}}")
    require(shown.returncode == 0, "report.design.commit", d.commit,
            f"is not a commit of the git history at {ROOT} (a confirmatory report is rendered in a checkout that "
            "holds its design commit)")
    sha, time = shown.stdout.split()
    require(_git("cat-file", "-e", f"{sha}:{d.note}").returncode == 0, "report.design.note", d.note,
            f"is not a file of commit {d.commit}: the design note must be committed with the design")
    return Commit(sha, int(time))


def check_runs(commit: Commit, cells: list[Cell], client) -> None:
    """Every cell's train run was trained from code holding the design commit and started after it (`client`: an
    MlflowClient of tracking.uri); otherwise one sentence naming the first cell that was not."""
    for cell in cells:
        where = f"{cell.variant} seed {cell.seed} ({cell.run_dir})"
        run_id = (read_run(cell.run_dir, "train.run_dir", "train it again with train.overwrite=true") or {}).get("run_id")
        try:
            run = client.get_run(run_id)
        except Exception:  # noqa: BLE001 - MLflow raises its own error types for an unknown id
            raise ConfigError(f"report.design.kind = 'confirmatory' is invalid for {where}: its MLflow run "
                              f"{run_id!r} is not in tracking.uri's store, so its start cannot be checked against "
                              "the design commit.") from None
        trained_at = run.data.tags.get("git_commit", "unknown")
        contains = _git("merge-base", "--is-ancestor", commit.sha, trained_at).returncode == 0
        require(contains, "report.design.commit", commit.sha[:12],
                f"{where} was trained from commit {trained_at[:12]}, which does not contain the design commit: "
                "a confirmatory study's runs come after its design")
        require(run.info.start_time >= 1000 * commit.time, "report.design.commit", commit.sha[:12],
                f"{where} started before the design commit was made: a confirmatory study's runs come after its "
                "design")


def context(cfg: DictConfig, runs: int) -> dict[str, str | int] | None:
    """The template's values (templates/macros.md.j2, design), or None where report.design.kind is null."""
    d = cfg.report.design
    if d.kind is None:
        return None
    if d.kind == "exploratory":
        return {"kind": "exploratory", "why": str(d.why).strip()}
    return {"kind": "confirmatory", "commit": str(d.commit), "note": str(d.note), "runs": runs}
