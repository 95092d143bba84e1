"""A committed report's verdict numbers recomputed from the exact episode counts its results/seeds.csv holds.

    python -m pipeline.report.recount [--out artifacts/recount] [--override KEY=VALUE ...] [REPORT_DIR ...]

Default: every committed report with a results/seeds.csv (reports/ and reports/*/). seeds.csv holds each seed's value
rounded to 6 digits (tables.num); a success or collision rate over n evaluation episodes (evaluate.episodes of the
report's experiment, which the report's text must state where it states one) is k / n, so k = round(rate * n), and
the rounding is accepted only where |rate - k / n| <= 0.5e-6 (anything else is refused in one sentence). The
recovered k / n then go through the report's own verdict code (an arms.Spec of seeds.csv's arms and questions, each
asked by summary.compare and decided by verdicts.decide, so pipeline/report/hypotheses.py), once exactly and once
cast to float32 as the rates were before eval.json held counts: that second pass gives the committed verdicts_*.csv
back (every p-value and verdict, in the committed columns; a seeds_needed can be smaller on today's finer power grid,
and is accepted only where the committed count's own simulation reaches the target), which shows the path is the
report's. Only the committed families (primary, secondary) are recomputed. SPL and the training-return AUC are
not counts: both passes use their 6-digit values, so their shifts and
means are as exact as that rounding (1e-6 off the committed ones in places).

Writes <out>/<report>/verdicts_primary.csv and verdicts_secondary.csv (the report's own table format) and
<out>/recount.md (every primary's Holm-adjusted TOST p and verdict, committed -> exact, and every verdict that
changes); reports/ is only read.
"""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from envs.config import ConfigError, require
from pipeline.cli import run_stage
from pipeline.outcomes import OUTCOMES
from pipeline.params import recompose
from pipeline.report import hypotheses, stats, tables
from pipeline.report.arms import CONTRAST, SHAPING, Contrast, Question, Spec, shaping_questions
from pipeline.report.measures import MEASURES, measure
from pipeline.report.summary import PRIMARY, SECONDARY, Comparison, Scores, Summary, compare
from pipeline.report.verdicts import decide

ROOT = Path(__file__).resolve().parents[2]
ROUNDING = 0.5e-6
"""Half a unit of seeds.csv's 6th digit: how far a stored rate may lie from its k / n."""
RATES = {rate for _, rate in OUTCOMES.values()}


def recover(value: float, n: int, where: str) -> float:
    """The exact rate k / n that a 6-digit rounded rate came from; refused where none lies within the rounding."""
    k = round(value * n)
    require(0 <= k <= n and abs(value - k / n) <= ROUNDING, "report", where,
            f"its rate {value!r} is not a count of {n} episodes rounded to 6 digits (nearest {k}/{n} = {k / n!r}); "
            "its counts cannot be recovered, re-evaluate its runs instead")
    return k / n


@dataclass(frozen=True)
class Committed:
    """A committed report: its folder, experiment config and per-seed values."""

    folder: Path
    experiment: str
    cfg: DictConfig
    arms: tuple[str, str] | None
    """A contrast report's (treatment, baseline) arm names; None: shaping against none."""
    values: dict[tuple[str, str, str, str], list[tuple[int, float]]]
    """(group, measure, variant, arm) -> [(seed, value)] in seeds.csv's order; arm: the shaping, or a contrast's arm."""


def experiment_of(folder: Path) -> str:
    """The experiment a report was written for: its report.md's title names it."""
    md = folder / "report.md"
    title = md.read_text().splitlines()[0] if md.is_file() else ""
    found = re.search(r"experiment `([^`]+)`", title)
    require(found is not None, "report", str(folder), "holds no lyapnav report.md whose title names its experiment")
    return found.group(1)


def episodes_of(folder: Path, cfg: DictConfig, overrides: tuple[str, ...] = ()) -> int:
    """Evaluation episodes per start mode: the experiment's evaluate.episodes (a contrast's arms: their own, which
    must agree), checked against the count the report's text states, where it states one."""
    contrast = OmegaConf.select(cfg, "report.contrast")
    arms = [recompose([f"experiment={contrast[a]}", *overrides]) for a in ("baseline", "treatment")] if contrast else [cfg]
    counts = {int(c.evaluate.episodes) for c in arms}
    require(len(counts) == 1, "report", str(folder), f"its arms evaluated {sorted(counts)} episodes per start mode")
    n = counts.pop()
    stated = {int(x) for x in re.findall(r"(\d+) single-goal episodes per run", (folder / "report.md").read_text())}
    require(stated <= {n}, "report", str(folder), f"its text states {sorted(stated)} episodes per start mode, its "
            f"experiment's evaluate.episodes is {n}")
    return n


def read(folder: Path, overrides: tuple[str, ...] = ()) -> Committed:
    """A committed report's seeds.csv with every rate recovered as k / n, and its experiment's config (with
    `overrides`, where the report was written with some)."""
    experiment = experiment_of(folder)
    try:
        cfg = recompose([f"experiment={experiment}", *overrides])
    except Exception:  # hydra's own error for a config that is gone
        raise ConfigError(f"report = {str(folder)!r} is invalid: its experiment {experiment!r} is not in conf/experiment/.") from None
    path = folder / "results" / "seeds.csv"
    require(path.is_file(), "report", str(folder), "has no results/seeds.csv (a report from before per-seed values "
            "were written): its numbers cannot be recomputed, rerun it")
    n = episodes_of(folder, cfg, overrides)
    values: dict[tuple[str, str, str, str], list[tuple[int, float]]] = {}
    with open(path) as fh:
        for i, row in enumerate(csv.DictReader(fh), start=2):
            arm = row.get("arm") or row["shaping"]
            value = float(row["value"])
            if row["measure"] in RATES:
                value = recover(value, n, f"{path}:{i}")
            values.setdefault((row["group"], row["measure"], row["variant"], arm), []).append((int(row["seed"]), value))
    arms = None
    if OmegaConf.select(cfg, "report.contrast") is not None:
        with open(folder / "results" / "verdicts_primary.csv") as fh:
            header = next(csv.reader(fh))
        # the contrast's tables name their arms seeds_<treatment>, seeds_<baseline>
        arms = tuple(h.removeprefix("seeds_") for h in header[-2:])
    return Committed(folder, experiment, cfg, arms, values)


def spec_of(report: Committed) -> Spec:
    """The report's arms and questions as its seeds.csv holds them (arms.shaping_spec / contrast_spec reads them from
    run dirs, which a committed report does not carry): an arm per variant (a contrast: per variant and experiment),
    a question per shaping against `none` (a contrast: per variant, treatment against baseline). The which-algorithm
    questions are left out: committed reports' tables have none, and their Holm family is their own."""
    keys = list(dict.fromkeys((v, arm) for _, _, v, arm in report.values))
    if report.arms:
        treated, base = report.arms
        variants = list(dict.fromkeys(v for v, _ in keys))
        c = report.cfg.report.contrast
        contrast = Contrast(str(c.key), (str(c.baseline), str(c.treatment)), (base, treated))
        arms = {f"{v} {name}": [] for name in (base, treated) for v in variants}
        questions = [Question(f"{v} {treated}", f"{v} {base}", v, treated, base, v, treated, CONTRAST)
                     for v in variants]
        return Spec(CONTRAST, arms, questions, contrast=contrast, variants=variants)
    arms = {v: [] for v, _ in keys}
    questions = shaping_questions({v: tuple(v.split("-", 1)) for v in arms})
    return Spec(SHAPING, arms, questions, variants=list(arms))


def summary_of(report: Committed, cast: Any = float) -> Summary:
    """Every question of the report asked (summary.compare) and decided by family (verdicts.decide) as the report
    does, from seeds.csv's values; `cast` each rate first (float: exact; float32: as the rates were stored before
    eval.json held counts)."""
    cfg, r = report.cfg, report.cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    spec = spec_of(report)

    def arm_key(name: str) -> tuple[str, str]:  # arm name -> seeds.csv's (variant, arm)
        return tuple(name.rsplit(" ", 1)) if report.arms else (name, name.split("-", 1)[1])

    groups = list(dict.fromkeys(g for g, _, _, _ in report.values))
    scores, found = [], []
    for group in groups:
        kind = "train" if group == "train" else "eval"
        for m in (m for m in MEASURES if m.group == kind):
            per = {n: np.array([float(cast(v)) if m.key in RATES else v
                                for _, v in report.values[(group, m.key, *arm_key(n))]]) for n in spec.arms}
            aggs = {n: stats.aggregate(x, reps, conf, seed, n, group, m.key) for n, x in per.items()}
            scores.append(Scores(group, m, per, aggs))
            found += [compare(cfg, q, group, m, per, aggs) for q in spec.questions]
    summary = Summary(spec, {}, {}, scores, found, 0, float(r.verdict.alpha), float(r.verdict.power.target))
    return decide(cfg, summary)


def verdict_tables(report: Committed, summary: Summary) -> dict[str, tables.Table]:
    """The committed families' verdict tables (primary, secondary), in the report's own format."""
    return {f: tables.verdict_table(summary, f, float(report.cfg.report.confidence)) for f in (PRIMARY, SECONDARY)}


def csv_rows(table: tables.Table) -> list[dict[str, str]]:
    """A table's CSV rows as csv.DictReader reads them back (the committed file's form)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.csv_header)
    w.writerows(table.csv_rows)
    return list(csv.DictReader(io.StringIO(buf.getvalue())))


def within_rounding(row: dict[str, str], column: str, value: str) -> bool:
    """A difference that seeds.csv's 6-digit rounding of a measure that is not a count explains: a shift or mean of SPL
    or the training-return AUC, 2e-6 apart at most (p-values and verdicts never qualify)."""
    if row["measure"] in RATES or column not in ("mean_diff", "shift", "shift_ci_low", "shift_ci_high"):
        return False
    try:
        return abs(float(row[column]) - float(value)) <= 2e-6
    except ValueError:
        return False


def finer_grid(cfg: DictConfig, summary: Summary, row: dict[str, str], column: str, value: str,
               c: Comparison) -> bool:
    """A seeds_needed that the power grid explains: the report was written on a coarser report.verdict.power.grid
    (each count simulates from its own generator, so a finer grid can only find a smaller count); accepted where the
    recomputed count is smaller and the committed count's own simulation, recomputed, reaches the target."""
    if column != "seeds_needed" or not (row[column].isdigit() and value.isdigit()) or int(value) >= int(row[column]):
        return False
    v, n = cfg.report.verdict, int(row[column])
    per = next(s.values for s in summary.scores if (s.group, s.measure.key) == (c.group, c.measure.key))
    level = float(v.alpha) / sum(1 for o in summary.comparisons if o.family == c.family)
    return hypotheses.seeds_needed(per[c.question.treated], per[c.question.baseline], c.measure.higher_is_better,
                                   c.margin, level, [n], float(v.power.target), int(v.power.sims),
                                   int(cfg.report.rliable.seed)) == n


def committed_rows(folder: Path, fam: str) -> list[dict[str, str]]:
    with open(folder / "results" / f"verdicts_{fam}.csv") as fh:
        return list(csv.DictReader(fh))


def question(row: dict[str, str]) -> str:
    return f"{row['algo']} {row['shaping']}, {measure(row['measure']).label} {row['group']}"


def recount(folders: list[Path], out: Path, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """Recompute every report in `folders`; write the exact verdict tables and recount.md into `out`."""
    reports = [read(f, overrides) for f in folders]  # every report checked before anything is written
    lines = ["| report | primary question | TOST p (Holm), committed | float32 recomputed | exact | verdict, committed "
             "-> exact |", "|---|---|---:|---:|---:|---|"]
    changes, mismatches, same_as_committed = [], [], {}
    for rep in reports:
        name = "paper (reports/)" if rep.folder.resolve() == (ROOT / "reports").resolve() else rep.folder.name
        exact = verdict_tables(rep, summary_of(rep))
        s32 = summary_of(rep, np.float32)
        as32 = verdict_tables(rep, s32)
        folder = out / (rep.folder.name if name != "paper (reports/)" else "paper")
        folder.mkdir(parents=True, exist_ok=True)
        for t in exact.values():
            t.write_csv(folder)
        # the committed columns only (the report's tables have gained some since: median_diff, p_mean, ...)
        differ = [(b, k, a[k], c) for f in exact
                  for b, a, c in zip(committed_rows(rep.folder, f), csv_rows(as32[f]),
                                     [c for c in s32.comparisons if c.family == f], strict=True)
                  for k in b if a[k] != b[k]]
        rounding = [d for d in differ if within_rounding(*d[:3])]
        grid = [d for d in differ if finer_grid(rep.cfg, s32, *d)]
        same_as_committed[name] = "yes" if not differ else "NO" if len(rounding) + len(grid) < len(differ) else (
            "yes but " + " and ".join(
                [f"{len(rounding)} SPL or AUC figures 1e-6 apart (seeds.csv's rounding of them)"] * bool(rounding)
                + [f"{len(grid)} seeds_needed smaller on today's finer report.verdict.power.grid (each committed count "
                   "checked: its own simulated power reaches the target)"] * bool(grid)))
        mismatches += [f"{name} {question(b)}: {k} {b[k]} committed, {v} recomputed" for b, k, v, c in differ
                       if not within_rounding(b, k, v) and not finer_grid(rep.cfg, s32, b, k, v, c)]
        for fam in (PRIMARY, SECONDARY):
            for before, f32, after in zip(committed_rows(rep.folder, fam), csv_rows(as32[fam]), csv_rows(exact[fam]),
                                          strict=True):
                if fam == PRIMARY:
                    lines.append(f"| {name} | {question(before)} | {before['p_equivalence_holm']} | "
                                 f"{f32['p_equivalence_holm']} | {after['p_equivalence_holm']} | {before['verdict']} -> "
                                 f"{after['verdict']} |")
                if before["verdict"] != after["verdict"]:
                    changes.append(f"- {name}, {fam}: {question(before)}: {before['verdict']} -> {after['verdict']}")
    text = "\n".join([
        "# Committed reports' verdicts from exact counts", "",
        "`python -m pipeline.report.recount` (pipeline/report/recount.py): rates recovered as k / n from each report's "
        "results/seeds.csv, decided by the report's own code; 'float32 recomputed' casts them to float32 first, as "
        "eval.json stored them before it held counts.", "", *lines, "",
        "float32 recomputation equal to the committed verdicts_*.csv, every p-value and verdict: "
        + "; ".join(f"{k} {v}" for k, v in same_as_committed.items()) + ".",
        *(f"- {d}" for d in mismatches), "",
        "Verdicts that change with exact rates: " + ("none." if not changes else ""), *changes, ""])
    (out / "recount.md").write_text(text)
    print(text)
    return {"out_dir": str(out), "reports": len(reports), "verdicts_changed": len(changes),
            "float32_equals_committed": same_as_committed}


def committed_reports(root: Path = ROOT / "reports") -> list[Path]:
    """reports/ and reports/*/ that hold a report.md (with or without seeds.csv: read() refuses those without)."""
    return [f for f in [root, *sorted(p for p in root.iterdir() if p.is_dir())] if (f / "report.md").is_file()]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reports", nargs="*", type=Path, help="report folders (default: every committed one with "
                    "results/seeds.csv)")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "recount")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override the reports were written with (the committed ones: none)")
    args = ap.parse_args(argv)
    folders = args.reports or [f for f in committed_reports() if (f / "results" / "seeds.csv").is_file()]
    run_stage(lambda _: recount(folders, args.out, tuple(args.override)), None)


if __name__ == "__main__":
    main(sys.argv[1:])
