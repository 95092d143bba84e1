"""A committed report's verdict numbers recomputed from the exact episode counts its results/seeds.csv holds.

    python -m pipeline.report.recount [--out artifacts/recount] [--override KEY=VALUE ...] [--rewrite] [REPORT_DIR ...]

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
changes); reports/ is only read. A report whose committed tables are the exact recomputation already (written from
counts, or rewritten) is said so and not recomputed again. With --rewrite, each report that is not has its verdict
part re-rendered in place from the exact counts (rewrite: the report stage's own verdict template, with the
which-algorithm family and the failing seeds it gained since), the rest of report.md byte for byte as it was.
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
from envs.schema import check_row
from pipeline.cli import run_stage
from pipeline.outcomes import OUTCOMES
from pipeline.params import recompose
from envs.atomic import staged
from pipeline.report import design, hypotheses, inputs, markdown, render, stats, tables
from pipeline.report.arms import CONTRAST, SHAPING, Contrast, Question, Spec, algorithm_questions, shaping_questions
from pipeline.report.measures import MEASURES, measure
from pipeline.report.summary import PRIMARY, SECONDARY, Comparison, Scores, Summary, Variant, ask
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
    try:
        rows = list(csv.DictReader(io.StringIO(path.read_text())))
    except (OSError, ValueError) as err:  # UnicodeDecodeError: bytes that are no text
        require(False, "report", str(folder), f"{path} is no text ({type(err).__name__}); rerun the report")
    for i, raw in enumerate(rows, start=2):
        row = check_row("seeds.csv", raw, "report", folder, f"{path}:{i}", "rerun the report")
        arm = row["arm"] or row["shaping"]
        require(arm is not None, "report", str(folder), f"{path}:{i} names neither an arm nor a shaping")
        value = row["value"]
        if row["measure"] in RATES:
            value = recover(value, n, f"{path}:{i}")
        values.setdefault((row["group"], row["measure"], row["variant"], arm), []).append((row["seed"], value))
    arms = None
    if OmegaConf.select(cfg, "report.contrast") is not None:
        with open(folder / "results" / "verdicts_primary.csv") as fh:
            header = next(csv.reader(fh))
        # the contrast's tables name their arms seeds_<treatment>, seeds_<baseline>
        arms = tuple(h.removeprefix("seeds_") for h in header[-2:])
    return Committed(folder, experiment, cfg, arms, values)


def spec_of(report: Committed, algorithms: bool = False) -> Spec:
    """The report's arms and questions as its seeds.csv holds them (arms.shaping_spec / contrast_spec reads them from
    run dirs, which a committed report does not carry): an arm per variant (a contrast: per variant and experiment),
    a question per shaping against `none` (a contrast: per variant, treatment against baseline), and with
    `algorithms` the which-algorithm questions (a Holm family of their own, so they move no other verdict: the check
    against the committed tables, which have none, leaves them out)."""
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
    variants = {v: tuple(v.split("-", 1)) for v in arms}
    questions = shaping_questions(variants) + (algorithm_questions(variants) if algorithms else [])
    return Spec(SHAPING, arms, questions, variants=list(arms))


def summary_of(report: Committed, cast: Any = float, algorithms: bool = False) -> Summary:
    """Every question of the report asked (summary.compare) and decided by family (verdicts.decide) as the report
    does, from seeds.csv's values; `cast` each rate first (float: exact; float32: as the rates were stored before
    eval.json held counts). Its arms carry no runs (a committed report has none), only their per-seed values."""
    cfg, r = report.cfg, report.cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    spec = spec_of(report, algorithms)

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
            found += ask(cfg, spec.questions, group, m, per, aggs)
    # an arm's algo and shaping as the tables label it: its variant's (a contrast's arm is "<variant> <value>")
    variants = {n: Variant(n, *n.split(" ", 1)[0].split("-", 1), runs=[]) for n in spec.arms}
    summary = Summary(spec, variants, {}, scores, found, 0, float(r.verdict.alpha), float(r.verdict.power.target))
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
    """A difference that seeds.csv's 6-digit rounding of a measure that is not a count explains: a shift, mean or median
    difference of SPL or the training-return AUC, 2e-6 apart at most (p-values and verdicts never qualify)."""
    if row["measure"] in RATES or column not in ("mean_diff", "median_diff", "shift", "shift_ci_low", "shift_ci_high"):
        return False
    try:
        return abs(float(row[column]) - float(value)) <= 2e-6
    except ValueError:
        return False


def written_from_counts(committed: list[dict[str, str]], exact: list[dict[str, str]]) -> bool:
    """Whether a committed table is the exact recomputation: every column of every row, but what seeds.csv's 6-digit
    rounding of a measure that is no count explains (its shifts 1e-6 apart, and the power counts a 1e-7 shift of
    its seeds can move by a grid step; the report stage read them whole)."""
    def explained(row: dict[str, str], column: str, value: str) -> bool:
        return within_rounding(row, column, value) or (
            row["measure"] not in RATES and column in ("seeds_needed", "seeds_assured"))

    return len(committed) == len(exact) and all(
        set(a) == set(b) and all(a[k] == b[k] or explained(a, k, b[k]) for k in a) for a, b in zip(committed, exact))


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


RECOUNTED = ("**Verdicts recounted from counts.** The verdict sections below ({sections}) and their tables in "
             "results/ ({files}, metrics.json's verdicts) were recomputed by `python -m pipeline.report.recount "
             "--rewrite` from results/seeds.csv: each success and collision rate recovered as its exact count over "
             "{n} episodes (k = round(rate x {n})), then decided by the report stage's own code. The runs stored those "
             "rates as float32; the other sections are theirs, as the report stage wrote them (their means and IQMs "
             "are within 1e-7 of exact).\n\n")
PARTS = {SHAPING: ("shaping_verdicts.md.j2", "Variants ", ("Did shaping help?", "Which algorithm?", "Seeds that fail",
                                                          "Generalisation: worlds never trained in")),
         CONTRAST: ("contrast_verdicts.md.j2", "Does `", ("Primary", "Secondary (exploratory)", "Seeds that fail"))}
"""Per kind of report: its verdict part's template, the line its text after the title starts with, and the part's
own "## " headings (the part runs from the first of them to the next heading that is none of them)."""


def splice(text: str, top: str, part: str, lead: str, headings: tuple[str, ...], where: str) -> str:
    """report.md with `top` between its title and the line starting with `lead` (what was there before, a design or
    recount note, goes), and its verdict part (from "## <headings[0]>" to the next "## " heading not in `headings`)
    replaced by `part`: every other section stays as it was, byte for byte."""
    lines = text.splitlines(keepends=True)
    own = {f"## {h}" for h in headings}
    at_lead = next((i for i, line in enumerate(lines) if line.startswith(lead)), None)
    start = next((i for i, line in enumerate(lines) if line.rstrip("\n") == f"## {headings[0]}"), None)
    require(at_lead is not None and start is not None and at_lead < start, "report", where,
            f"its report.md has no line starting {lead!r} followed by a '## {headings[0]}' section to rewrite")
    end = next((i for i in range(start + 1, len(lines))
                if lines[i].startswith("## ") and lines[i].rstrip("\n") not in own), len(lines))
    return "".join([lines[0], "\n", top, *lines[at_lead:start], part, *lines[end:]])


def rewrite(rep: Committed, summary: Summary, n: int) -> None:
    """A committed report's verdict part re-rendered from `summary` (exact counts, with the which-algorithm family):
    report.md's verdict sections and design note, results/' verdict and failing tables, metrics.json's verdicts.
    Everything is rendered before anything is written; each file is replaced whole (envs.atomic)."""
    cfg, kind = rep.cfg, summary.spec.kind
    template, lead, headings = PARTS[kind]
    if kind == CONTRAST:
        context, tabs = render.contrast_verdicts(cfg, summary)
        metrics = tables.contrast_metrics(summary)
    else:
        world = cfg.env.name
        general = rep.folder / "results" / "generalisation.csv"
        if general.is_file():  # the train world as the report stage read it from eval.json
            world = next(csv.DictReader(general.open()))["train_world"]
        context, tabs = render.shaping_verdicts(cfg, summary, str(world))
        metrics = tables.add_comparisons(inputs.json_dict(rep.folder / "metrics.json"), summary.comparisons)
    part = markdown.render(template, context)
    top = design_note(cfg, summary) + RECOUNTED.format(
        sections=", ".join(f'"{h}"' for h in headings if f"## {h}\n" in part),
        files=", ".join(f"{t.name}.csv" for t in tabs), n=n)
    md = splice((rep.folder / "report.md").read_text(), top, part, lead, headings, str(rep.folder))
    with staged(rep.folder / "results", only=tuple(f"{t.name}.csv" for t in tabs)) as tmp:
        for t in tabs:
            t.write_csv(tmp)
    with staged(rep.folder, only=("report.md", "metrics.json")) as tmp:
        (tmp / "report.md").write_text(md)
        tables.write_metrics(tmp / "metrics.json", metrics)


def design_note(cfg: DictConfig, summary: Summary) -> str:
    """The report's design note (templates/macros.md.j2, design), as the report stage writes it."""
    seeds = sum(len(v) for v in next(s.values for s in summary.scores).values())
    return markdown.macro("design")(design.context(cfg, seeds))


def committed_rows(folder: Path, fam: str) -> list[dict[str, str]]:
    with open(folder / "results" / f"verdicts_{fam}.csv") as fh:
        return list(csv.DictReader(fh))


def question(row: dict[str, str]) -> str:
    return f"{row['algo']} {row['shaping']}, {measure(row['measure']).label} {row['group']}"


def recount(folders: list[Path], out: Path, overrides: tuple[str, ...] = (), rewrite_: bool = False) -> dict[str, Any]:
    """Recompute every report in `folders`; write the exact verdict tables and recount.md into `out`, and with
    `rewrite_` re-render each report whose committed verdicts are not the exact ones (see rewrite)."""
    reports = [read(f, overrides) for f in folders]  # every report checked before anything is written
    rewrites = []
    lines = ["| report | primary question | TOST p (Holm), committed | float32 recomputed | exact | verdict, committed "
             "-> exact |", "|---|---|---:|---:|---:|---|"]
    changes, mismatches, same_as_committed = [], [], {}
    for rep in reports:
        name = "paper (reports/)" if rep.folder.resolve() == (ROOT / "reports").resolve() else rep.folder.name
        # with the which-algorithm family when rewriting: a Holm family of its own, so the others are the same
        exact_summary = summary_of(rep, algorithms=rewrite_)
        exact = verdict_tables(rep, exact_summary)
        folder = out / (rep.folder.name if name != "paper (reports/)" else "paper")
        folder.mkdir(parents=True, exist_ok=True)
        for t in exact.values():
            t.write_csv(folder)
        if all(written_from_counts(committed_rows(rep.folder, f), csv_rows(exact[f])) for f in exact):
            same_as_committed[name] = "yes, exactly: written from counts"
            lines += [f"| {name} | {question(b)} | {b['p_equivalence_holm']} | - | {b['p_equivalence_holm']} | "
                      f"{b['verdict']} -> {b['verdict']} |" for b in committed_rows(rep.folder, PRIMARY)]
            continue
        if rewrite_:
            rewrites.append((rep, exact_summary))
        s32 = summary_of(rep, np.float32)
        as32 = verdict_tables(rep, s32)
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
    for rep, summary in rewrites:  # every report recomputed first: a refusal above leaves reports/ as it was
        rewrite(rep, summary, episodes_of(rep.folder, rep.cfg, overrides))
    if rewrites:
        text += "\nRewritten from exact counts (`--rewrite`): " + ", ".join(str(r.folder) for r, _ in rewrites) + ".\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "recount.md").write_text(text)
    print(text)
    return {"out_dir": str(out), "reports": len(reports), "verdicts_changed": len(changes),
            "float32_equals_committed": same_as_committed, "rewritten": [str(r.folder) for r, _ in rewrites]}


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
    ap.add_argument("--rewrite", action="store_true", help="re-render each report whose committed verdicts are not "
                    "the exact ones: its verdict sections, verdict and failing tables and metrics.json's verdicts, "
                    "from its counts (every other section stays as it is)")
    args = ap.parse_args(argv)
    folders = args.reports or [f for f in committed_reports() if (f / "results" / "seeds.csv").is_file()]
    run_stage(lambda _: recount(folders, args.out, tuple(args.override), args.rewrite), None)


if __name__ == "__main__":
    main(sys.argv[1:])
