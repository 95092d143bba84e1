"""A committed report's verdict numbers recomputed from the exact episode counts its results/seeds.csv holds.

    python -m pipeline.report.recount [--out artifacts/recount] [--override KEY=VALUE ...] [REPORT_DIR ...]

Default: every committed report with a results/seeds.csv (reports/ and reports/*/). seeds.csv holds each seed's value
rounded to 6 digits (tables.num); a success or collision rate over n evaluation episodes (evaluate.episodes of the
report's experiment, which the report's text must state where it states one) is k / n, so k = round(rate * n), and
the rounding is accepted only where |rate - k / n| <= 0.5e-6 (anything else is refused in one sentence). The
recovered k / n then go through the report's own verdict code (summary.compare and summary.family, so
pipeline/report/hypotheses.py), once exactly and once cast to float32 as the rates were before eval.json held counts:
that second pass gives the committed verdicts_*.csv back (every p-value and verdict), which shows the path is the
report's. SPL and the training-return AUC are not counts: both passes use their 6-digit values, so their shifts and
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
from pipeline.report import stats, tables
from pipeline.report.measures import BASELINE, MEASURES, measure
from pipeline.report.summary import PRIMARY, SECONDARY, Comparison, Summary, compare, family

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


def comparisons(report: Committed, cast: Any = float) -> list[Comparison]:
    """Every question of the report, decided by family as the report decides them; `cast` each rate first
    (float: exact; float32: as the rates were stored before eval.json held counts)."""
    cfg, r = report.cfg, report.cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)

    def x(key: tuple[str, str, str, str]) -> np.ndarray:
        return np.array([float(cast(v)) if key[1] in RATES else v for _, v in report.values[key]])

    groups = list(dict.fromkeys(g for g, _, _, _ in report.values))
    variants = list(dict.fromkeys(v for _, _, v, _ in report.values))
    out, arrays = [], {}
    for group in groups:
        kind = "train" if group == "train" else "eval"
        for m in (m for m in MEASURES if m.group == kind):
            for v in variants:
                if report.arms:  # a contrast: per variant, the treatment's seeds against the baseline's
                    (treated, base), algo = report.arms, v
                    names = (f"{v} {treated}", f"{v} {base}")
                    kx, ky = (group, m.key, v, treated), (group, m.key, v, base)
                else:  # shaping against none, per algorithm
                    algo, treated = v.split("-", 1)
                    if treated == BASELINE or f"{algo}-{BASELINE}" not in variants:
                        continue
                    names = (v, f"{algo}-{BASELINE}")
                    kx, ky = (group, m.key, v, treated), (group, m.key, names[1], BASELINE)
                xs, ys = x(kx), x(ky)
                ax, ay = (stats.aggregate(a, reps, conf, seed, nm, group, m.key) for a, nm in ((xs, names[0]), (ys, names[1])))
                c = compare(cfg, algo, treated, group, m, xs, ys, ax, ay, names)
                arrays[(c.algo, c.shaping, c.group, c.measure.key)] = (xs, ys)
                out.append(c)

    def xy(c: Comparison) -> tuple[np.ndarray, np.ndarray]:
        return arrays[(c.algo, c.shaping, c.group, c.measure.key)]

    decided = {(c.algo, c.shaping, c.group, c.measure.key): c for f in (PRIMARY, SECONDARY) for c in family(cfg, out, xy, f)}
    return [decided[(c.algo, c.shaping, c.group, c.measure.key)] for c in out]


def verdict_tables(report: Committed, found: list[Comparison]) -> dict[str, tables.Table]:
    summary = Summary({}, {}, [], found, 0, float(report.cfg.report.verdict.alpha))
    return {f: tables.verdict_table(summary, f, float(report.cfg.report.confidence), arms=report.arms)
            for f in (PRIMARY, SECONDARY)}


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
        exact = verdict_tables(rep, comparisons(rep))
        as32 = verdict_tables(rep, comparisons(rep, np.float32))
        folder = out / (rep.folder.name if name != "paper (reports/)" else "paper")
        folder.mkdir(parents=True, exist_ok=True)
        for t in exact.values():
            t.write_csv(folder)
        differ = [(b, k, a[k]) for f in exact for b, a in zip(committed_rows(rep.folder, f), csv_rows(as32[f]), strict=True)
                  for k in b if a[k] != b[k]]
        rounding = [d for d in differ if within_rounding(*d)]
        same_as_committed[name] = "yes" if not differ else (
            f"yes but {len(rounding)} SPL or AUC figures 1e-6 apart (seeds.csv's rounding of them)"
            if len(rounding) == len(differ) else "NO")
        mismatches += [f"{name} {question(b)}: {k} {b[k]} committed, {v} recomputed" for b, k, v in differ
                       if not within_rounding(b, k, v)]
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
