"""pipeline.report.recount: a report's verdict numbers recomputed from the counts its seeds.csv holds."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from envs.config import ConfigError
from pipeline import report
from pipeline.report import recount
from tests.pipeline.test_report import fake_runs, make_cfg

# what make_cfg changes from the experiment's config that the verdicts read
OVERRIDES = ("report.rliable.reps=200", "report.verdict.power.sims=50")


def test_recover_takes_k_over_n_within_the_rounding_only():
    assert recount.recover(0.955, 200, "x") == 191 / 200 and recount.recover(0.0, 200, "x") == 0.0
    # float32's 0.95499998 rounded to 6 digits is 0.955 again; 0.9551 is no count of 200
    assert recount.recover(round(0.9549999833106995, 6), 200, "x") == 0.955
    with pytest.raises(ConfigError, match=r"^report = 'seeds.csv:7' is invalid: its rate 0.9551 is not a count of 200"):
        recount.recover(0.9551, 200, "seeds.csv:7")


def test_recount_gives_the_reports_own_verdicts_back(tmp_path, capsys):
    """A report written from eval.json's counts, recounted from its seeds.csv alone: the same verdict tables, every
    column (but the AUC's power counts, see below); a seeds.csv whose rate is no count is refused with exit 2 and
    nothing written."""
    cfg = make_cfg(tmp_path)
    fake_runs(cfg)
    report.run(cfg)
    folder = Path(cfg.report.out_dir)
    out = tmp_path / "recount"
    result = recount.recount([folder], out, OVERRIDES)
    assert result["reports"] == 1 and result["verdicts_changed"] == 0
    for fam in ("primary", "secondary"):
        ours = list(csv.DictReader((out / folder.name / f"verdicts_{fam}.csv").open()))
        theirs = list(csv.DictReader((folder / "results" / f"verdicts_{fam}.csv").open()))
        assert len(ours) == len(theirs) and list(ours[0]) == list(theirs[0])
        for a, b in zip(ours, theirs):
            # the training-return AUC is no count: seeds.csv holds it to 6 digits, and the assurance simulation
            # (each study drawn from a bootstrap resample) can land on another grid step from 1e-7 apart
            loose = ("seeds_needed", "seeds_assured") if a["measure"] == "return_auc" else ()
            assert {k: v for k, v in a.items() if k not in loose} == {k: v for k, v in b.items() if k not in loose}
    assert "| reports | ppo lyapunov, success rate random |" in (out / "recount.md").read_text()

    damaged = tmp_path / "damaged"
    shutil.copytree(folder, damaged)
    path = damaged / "results" / "seeds.csv"
    rows = list(csv.reader(path.open()))
    i = next(i for i, r in enumerate(rows) if r[-2] == "success_rate")
    rows[i][-1] = str(float(rows[i][-1]) + 1e-4)
    with path.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        recount.main([str(damaged), "--out", str(tmp_path / "never"), *(f"--override={o}" for o in OVERRIDES)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and f"error: report = '{path}:{i + 1}' is invalid: its rate" in err
    assert not (tmp_path / "never").exists()


def test_rewrite_renders_a_float32_reports_verdicts_from_its_counts_and_leaves_the_rest(tmp_path):
    """A committed report whose verdict tables are not the exact ones (here: one p-value as a float32 rate would have
    made it, and no Seeds-that-fail section yet) is re-rendered by --rewrite: its verdict part and tables are the
    report stage's own from the counts again, every other line of report.md byte for byte as it was, a note says so;
    a second --rewrite finds it exact and writes nothing."""
    cfg = make_cfg(tmp_path)
    fake_runs(cfg)
    report.run(cfg)
    folder = Path(cfg.report.out_dir)
    res = folder / "results"
    original = {p.name: p.read_text() for p in (folder / "report.md", res / "verdicts_primary.csv",
                                                 res / "verdicts_secondary.csv", res / "failing.csv")}
    metrics = json.loads((folder / "metrics.json").read_text())

    # the report as the float32 code wrote it: another TOST p, no failing seeds
    rows = list(csv.DictReader((res / "verdicts_primary.csv").open()))
    stale = rows[0]["p_equivalence_holm"]
    rows[0]["p_equivalence_holm"] = "0.999"
    with (res / "verdicts_primary.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    md = original["report.md"]
    a, b = md.index("## Seeds that fail"), md.index("## Evaluation ")
    (folder / "report.md").write_text(md[:a] + md[b:])
    (res / "failing.csv").unlink()

    result = recount.recount([folder], tmp_path / "out", OVERRIDES, rewrite_=True)
    assert result["rewritten"] == [str(folder)]
    new = (folder / "report.md").read_text()
    note = new.splitlines(keepends=True)[2]
    assert note.startswith("**Verdicts recounted from counts.**") and '"Seeds that fail"' in note
    # every line but the note is the report stage's (the AUC rows aside: seeds.csv holds the AUC to 6 digits)
    back = [x for x in new.replace(note + "\n", "", 1).splitlines() if "training return (AUC)" not in x]
    assert back == [x for x in md.splitlines() if "training return (AUC)" not in x]
    assert (res / "failing.csv").read_text() == original["failing.csv"]
    again = list(csv.DictReader((res / "verdicts_primary.csv").open()))
    assert again[0]["p_equivalence_holm"] == stale
    # metrics.json's verdicts are the report's own again, the same keys
    assert json.loads((folder / "metrics.json").read_text()).keys() == metrics.keys()

    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    second = recount.recount([folder], tmp_path / "out2", OVERRIDES, rewrite_=True)
    assert second["rewritten"] == [] and {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    assert all(v.startswith("yes") for v in second["float32_equals_committed"].values())
