"""The report's tables as data (a header and rows), written as CSV and read by the markdown template,
and metrics.json: every number rounded to 6 digits, structured per algorithm, group and measure."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.report.measures import GROUP_LABELS, PAPER_TABLE2, algo_label, group_label, label, margin_text, split_group
from pipeline.report import failing, hypotheses
from pipeline.report.stats import Aggregate
from pipeline.report.summary import ALGORITHM, Comparison, Summary


@dataclass(frozen=True)
class Table:
    """One table: markdown cells (formatted) and CSV cells (numbers), over the same rows."""

    name: str
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str]
    csv_rows: list[list[Any]]
    notes: tuple[str, ...] = ()
    """Sentences the report prints under the table (a verdict table: where its two tests disagree)."""

    def write_csv(self, folder: Path) -> None:
        with open(folder / f"{self.name}.csv", "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.csv_header)
            w.writerows(self.csv_rows)


def num(x: float | None, digits: int = 6) -> float | None:
    """A number for CSV and metrics.json: rounded, and None for a missing or unbounded one (strict JSON)."""
    return None if x is None or not math.isfinite(x) else round(float(x), digits)


def _bound(x: float, fmt) -> str:
    return fmt(x) if math.isfinite(x) else ("-∞" if x < 0 else "+∞")


def fmt_ci(ci: tuple[float, float] | None, fmt) -> str:
    return "n/a (1 seed)" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]"


def _seeds(n: tuple[int, int]) -> str:
    return f"{n[0]} vs {n[1]}"


def verdict_text(c: Comparison, subject: str, power_target: float) -> str:
    """A comparison's verdict as the report writes it: the margin of an equivalence, the seeds an inconclusive
    question would need (for `power_target`); a difference names the treatment, `subject` ("shaping better",
    "gazebo worse")."""
    margin = margin_text(c.measure, c.margin)
    said = {hypotheses.BETTER: f"{subject} better", hypotheses.WORSE: f"{subject} worse"}.get(c.verdict, c.verdict)
    if c.verdict == hypotheses.EQUIVALENT:
        return f"equivalent within ±{margin}"
    if c.within_margin:  # both tests rejected: a real difference, smaller than the margin
        return f"{said}, by less than ±{margin}"
    if c.verdict == hypotheses.INCONCLUSIVE and c.decided_by:
        return f"inconclusive ({c.decided_by}: undecided at its last interim)"
    if c.verdict == hypotheses.INCONCLUSIVE:
        need, assured = c.seeds_needed, c.seeds_assured
        power = f"~{need} seeds a side for {pct(power_target)} power" if need else "over the power grid's seeds"
        if need:  # assurance needs at least as many: say how many, or that the grid holds too few
            power += f", ~{assured} for {pct(power_target)} assurance" if assured else ", more for assurance"
        return f"inconclusive ({power})"
    return said


def verdict_value(c: Comparison) -> str:
    """The verdict as CSV and metrics.json hold it: hypotheses.VERDICTS, an algorithm question's difference named
    for its first algorithm ("first better") rather than for shaping."""
    return c.verdict.replace(hypotheses.BETTER.split()[0], "first") if c.family == ALGORITHM else c.verdict


def _pv(x: float) -> str:
    return f"{x:.2g}" if x < 0.01 else f"{x:.3f}"


def _p(c: Comparison, x: float) -> str:
    # a sequential study's primary is decided by its method, not by these p-values
    return c.decided_by if c.decided_by else _pv(x)


def disagreement(c: Comparison, what: str, alpha: float) -> str | None:
    """A sentence where the rank test and the mean-difference test (or the medians and the means) disagree on a
    question; None where they agree (or a sequential method decided it)."""
    if c.decided_by:
        return None
    m, t = c.measure, c.test
    ranks = c.verdict in (hypotheses.BETTER, hypotheses.WORSE)
    means = c.p_mean_adj <= alpha
    both = f"(means {m.diff(t.mean_diff)}, medians {m.diff(t.median_diff)})"
    if ranks and not means:
        return (f"{what}: the rank test shows a difference, the mean-difference test does not (Holm p = "
                f"{_pv(c.p_mean_adj)}): the effect is in the ranks, not in the means {both}.")
    if means and not ranks:
        return (f"{what}: the mean-difference test shows a difference (Holm p = {_pv(c.p_mean_adj)}), the rank test "
                f"does not: the means move, the ranks do not {both}; the verdict rests on the rank test.")
    if t.mean_diff * t.median_diff < 0:
        return f"{what}: the means and the medians move in opposite directions {both}."
    return None


def p_adjusted(c: Comparison) -> tuple[float | None, float | None]:
    """The Holm-adjusted p-values as CSV and metrics.json hold them: none where a sequential method decided."""
    return (None, None) if c.decided_by else (num(c.p_difference_adj), num(c.p_equivalence_adj))


def _agg_csv(a: Aggregate) -> list[float | None]:
    return [num(a.iqm), *(num(x) for x in a.iqm_ci or (None, None)),
            num(a.mean), *(num(x) for x in a.mean_ci or (None, None))]


def table2(summary: Summary, confidence: float) -> Table:
    """The paper's Table 2: min / max / avg of the seed-mean smoothed return, beside the paper's numbers."""
    rows, csv_rows = [], []
    for name, v in summary.variants.items():
        t, paper = v.table2, PAPER_TABLE2.get((v.algo, v.shaping))
        p = [f"{x:.2f}" for x in paper] if paper else ["-", "-", "-"]
        rows.append([label(v.algo, v.shaping), str(len(v.runs)),
                     *(f"{t[k]:.2f}" for k in ("min", "max", "avg")), fmt_ci(v.table2_avg.mean_ci, "{:.2f}".format), *p])
        csv_rows.append([name, len(v.runs), *(num(t[k]) for k in ("min", "max", "avg")),
                         *(num(x) for x in v.table2_avg.mean_ci or (None, None)), *(paper or (None,) * 3)])
    return Table(
        "table2",
        ["variant", "seeds", "min", "max", "avg", f"avg {int(100 * confidence)}% CI",
         "paper min", "paper max", "paper avg"],
        rows,
        ["variant", "seeds", "min", "max", "avg", "avg_ci_low", "avg_ci_high", "paper_min", "paper_max",
         "paper_avg"],
        csv_rows,
    )


def scores_table(summary: Summary, group: str) -> Table:
    """One group's measures per variant: IQM [CI] and mean [CI] over seeds."""
    rows_of = [s for s in summary.scores if s.group == group]
    header, csv_header = ["variant", "seeds"], ["variant", "seeds"]
    for s in rows_of:
        header += [f"{s.measure.label}: IQM [CI]", f"{s.measure.label}: mean [CI]"]
        csv_header += [f"{s.measure.key}_{k}" for k in ("iqm", "iqm_ci_low", "iqm_ci_high", "mean",
                                                        "mean_ci_low", "mean_ci_high")]
    rows, csv_rows = [], []
    for name, v in summary.variants.items():
        row, crow = [label(v.algo, v.shaping), str(len(v.runs))], [name, len(v.runs)]
        for s in rows_of:
            a, f = s.aggregates[name], s.measure.value
            row += [f"{f(a.iqm)} {fmt_ci(a.iqm_ci, f)}", f"{f(a.mean)} {fmt_ci(a.mean_ci, f)}"]
            crow += _agg_csv(a)
        rows.append(row)
        csv_rows.append(crow)
    return Table(f"scores_{group}", header, rows, csv_header, csv_rows)


def pct(level: float) -> str:
    """A confidence level as the report writes it: 95%, 99.64%."""
    return f"{100 * level:.4g}%"


def verdict_table(summary: Summary, family: str, confidence: float) -> Table:
    """One family's questions: means, the shift and its interval, P(improvement), both tests' Holm-adjusted
    p-values, the verdict and the seeds an inconclusive one would need; the arms named as the spec names them."""
    spec, algorithms = summary.spec, family == ALGORITHM
    rows, csv_rows = [], []
    # an algorithm question's sides are two algorithms of one shaping; the others' the spec's two arms
    (treated, base), columns = (("first", "second"), ("shaping", "algorithms")) if algorithms else \
        (spec.labels, spec.columns)
    notes: list[str | None] = []
    for c in (c for c in summary.comparisons if c.family == family):
        imp, m, t, q = c.improvement, c.measure, c.test, c.question
        lo, hi = c.shift_ci
        margin = f"±{margin_text(m, c.margin)}" if c.margin > 0 else "none"
        what = (f"{algo_label(q.treatment)} vs {algo_label(q.control)}" if algorithms
                else f"{q.treatment} vs {q.control}")
        rows.append([q.title, what, f"{m.label} {group_label(c.group)}",
                     f"{m.diff(t.mean_diff)}", f"{m.diff(t.median_diff)}",
                     f"{m.diff(c.shift)} [{_bound(lo, m.diff)}, {_bound(hi, m.diff)}]",
                     f"{imp.p:.2f} {fmt_ci(imp.ci, '{:.2f}'.format)}", _p(c, c.p_difference_adj), _pv(c.p_mean_adj),
                     f"{_p(c, c.p_equivalence_adj)} ({margin})",
                     f"**{verdict_text(c, q.named, summary.power_target)}**", _seeds(c.seeds)])
        adj_d, adj_e = p_adjusted(c)
        csv_rows.append([q.subject, q.treatment, *([q.control] if algorithms else []), c.group, m.key, c.family,
                         num(t.mean_diff), num(t.median_diff), num(c.shift), num(lo),
                         num(hi), num(imp.p), *(num(x) for x in imp.ci or (None, None)), num(t.p_difference),
                         adj_d, num(t.p_mean), num(c.p_mean_adj), num(t.p_equivalence), adj_e, num(c.margin),
                         verdict_value(c), c.seeds_needed, c.seeds_assured, *c.seeds])
        notes.append(disagreement(c, f"{q.title} {what}, {m.label} {group_label(c.group)}", summary.alpha))
    return Table(
        f"verdicts_{family}",
        [*columns, "measure", f"mean {treated} - {base}", f"median {treated} - {base}",
         f"shift [{pct(1 - 2 * summary.alpha / max(len(rows), 1))} interval]",
         f"P(improvement) [{int(100 * confidence)}% CI]", "p difference (Holm)", "p mean difference (Holm)",
         "p equivalence (Holm, margin)", "verdict", "seeds"],
        rows,
        [*(("shaping", "algo", "versus") if algorithms else ("algo", "shaping")), "group", "measure", "family",
         "mean_diff", "median_diff", "shift", "shift_ci_low", "shift_ci_high",
         "p_improvement", "p_ci_low", "p_ci_high", "p_difference", "p_difference_holm", "p_mean", "p_mean_holm",
         "p_equivalence",
         "p_equivalence_holm", "margin", "verdict", "seeds_needed", "seeds_assured", f"seeds_{treated}",
         f"seeds_{base}"],
        csv_rows,
        tuple(n for n in notes if n),
    )


def generalisation(summary: Summary, train_world: str) -> Table | None:
    """Train world x eval world (x start mode) -> success, collision and SPL per variant (IQM [CI] over seeds), with
    each shaping's verdict on success: the main table's statistics, one row per world, start and variant.

    None when the runs were evaluated in their train world only (no evaluate.worlds)."""
    groups = [g for g, ms in summary.groups.items() if ms[0].group == "eval"]
    if not any(split_group(g)[1] for g in groups):
        return None
    keys = ("success_rate", "collision_rate", "spl")
    scores = {(s.group, s.measure.key): s for s in summary.scores}
    verdicts = {(c.group, c.measure.key, c.question.treated): c for c in summary.comparisons if c.family != ALGORITHM}
    rows, csv_rows = [], []
    for g in groups:
        start, world = split_group(g)
        for name, v in summary.variants.items():
            n = len(scores[(g, keys[0])].values[name])  # its seeds (a recounted report has no runs, only values)
            row = [train_world, world or f"{train_world} (trained in)", GROUP_LABELS.get(start, start),
                   label(v.algo, v.shaping), str(n)]
            crow: list[Any] = [train_world, world or train_world, start, name, n]
            for k in keys:
                s = scores[(g, k)]
                a, f = s.aggregates[name], s.measure.value
                row.append(f"{f(a.iqm)} {fmt_ci(a.iqm_ci, f)}")
                crow += [num(a.iqm), *(num(x) for x in a.iqm_ci or (None, None))]
            c = verdicts.get((g, "success_rate", name))
            row.append("-" if c is None else f"P = {c.improvement.p:.2f}: "
                       f"{verdict_text(c, c.question.named, summary.power_target)} ({_seeds(c.seeds)})")
            crow.append(None if c is None else c.verdict)
            rows.append(row)
            csv_rows.append(crow)
    return Table(
        "generalisation",
        ["train world", "eval world", "start", "variant", "seeds", "success: IQM [CI]", "collision: IQM [CI]",
         "SPL: IQM [CI]", "success vs w/o RS: verdict"],
        rows,
        ["train_world", "eval_world", "start", "variant", "seeds",
         *(f"{k}_{x}" for k in keys for x in ("iqm", "iqm_ci_low", "iqm_ci_high")), "success_verdict"],
        csv_rows,
    )


def seed_values(summary: Summary) -> Table:
    """Every seed's value of every measure: what the statistics resample, so a reader (or
    benchmarks/verdict_power.py --seeds-csv) can redo them from the committed report alone."""
    rows = []
    for s in summary.scores:
        for name, v in summary.variants.items():
            rows += [[name, v.algo, v.shaping, r.cell.experiment, r.cell.seed, s.group, s.measure.key, num(x)]
                     for r, x in zip(v.runs, s.values[name])]
    return Table("seeds", [], [], ["variant", "algo", "shaping", "experiment", "seed", "group", "measure", "value"],
                 rows)


def failing_seeds(summary: Summary, cfg) -> Table:
    """Per arm, on the primary measure: the seeds below report.failing.below (their share and its Clopper-Pearson
    interval at report.confidence) and the nonparametric tolerance interval of the seeds."""
    f, conf, p = cfg.report.failing, float(cfg.report.confidence), cfg.report.verdict.primary
    s = next(s for s in summary.scores if s.group == str(p.group) and s.measure.key == str(p.measure))
    m, content, level = s.measure, float(f.content), float(f.confidence)
    rows, csv_rows = [], []
    for name, v in summary.variants.items():
        r = failing.failing(s.values[name], float(f.below), m.higher_is_better, content, level, conf)
        lo, hi = r.tolerance
        where = f"[{m.value(lo)}, {m.value(hi)}]"
        if not r.reached:  # too few seeds for the declared confidence: [min, max] and what it gives
            where += f" (min to max: {pct(r.achieved)} confidence)"
        rows.append([name if summary.spec.contrast else label(v.algo, v.shaping), str(r.seeds),
                     f"{r.failed} ({pct(r.failed / r.seeds)}) {fmt_ci(r.ci, pct)}", where])
        csv_rows.append([name, r.seeds, r.failed, num(r.failed / r.seeds), num(r.ci[0]), num(r.ci[1]), num(lo), num(hi),
                         num(r.achieved), r.reached])
    side = "below" if m.higher_is_better else "above"
    return Table(
        "failing",
        ["variant", "seeds", f"seeds {side} {m.value(float(f.below))} [{int(100 * conf)}% CI]",
         f"{pct(content)} of seeds within ({pct(level)} confidence)"],
        rows,
        ["variant", "seeds", "failed", "share", "share_ci_low", "share_ci_high", "tolerance_low", "tolerance_high",
         "tolerance_confidence", "tolerance_reached"],
        csv_rows)


def contrast_means(summary: Summary, confidence: float) -> Table:
    """A contrast report's means: per question and measure, both arms' mean over seeds with its CI."""
    treated, base = summary.spec.labels
    rows, csv_rows = [], []
    for s in summary.scores:
        m = s.measure
        for q in summary.spec.questions:
            b, t = s.aggregates[q.baseline], s.aggregates[q.treated]
            nb, nt = len(s.values[q.baseline]), len(s.values[q.treated])
            rows.append([q.subject, f"{m.label} {group_label(s.group)}",
                         f"{m.value(b.mean)} {fmt_ci(b.mean_ci, m.value)}",
                         f"{m.value(t.mean)} {fmt_ci(t.mean_ci, m.value)}", f"{nb}"])
            csv_rows.append([q.subject, s.group, m.key, num(b.mean), num(b.iqm), num(t.mean), num(t.iqm), nb, nt])
    return Table(
        "means",
        ["variant", "measure", f"{base}: mean [{int(100 * confidence)}% CI]",
         f"{treated}: mean [{int(100 * confidence)}% CI]", "seeds a side"],
        rows, ["variant", "group", "measure", f"mean_{base}", f"iqm_{base}", f"mean_{treated}", f"iqm_{treated}",
               f"seeds_{base}", f"seeds_{treated}"], csv_rows)


def contrast_seeds(summary: Summary) -> Table:
    """A contrast report's per-seed values: every arm's seed of every measure, the arm by its key's value."""
    treated, base = summary.spec.labels
    questions = summary.spec.questions
    sides = ((base, [q.baseline for q in questions]), (treated, [q.treated for q in questions]))
    rows = []
    for s in summary.scores:
        for side, arms in sides:
            for arm in arms:
                v = summary.variants[arm]
                rows += [[v.algo + "-" + v.shaping, side, seed, s.group, s.measure.key, num(float(x))]
                         for seed, x in zip(v.seeds, s.values[arm], strict=True)]
    return Table("seeds", [], [], ["variant", "arm", "seed", "group", "measure", "value"], rows)


def contrast_metrics(summary: Summary) -> dict[str, Any]:
    """A contrast report's metrics.json: its key and arms, and every question's verdict and adjusted p-values."""
    c0 = summary.spec.contrast
    treated, base = c0.names
    out: dict[str, Any] = {"contrast": {"key": c0.key, "baseline": base, "treatment": treated}, "verdicts": {}}
    for c in summary.comparisons:
        adj_d, adj_e = p_adjusted(c)
        out["verdicts"][f"{c.question.subject}/{c.group}/{c.measure.key}"] = {
            "family": c.family, "verdict": verdict_text(c, treated, summary.power_target), "shift": num(c.shift),
            "p_difference_holm": adj_d, "p_equivalence_holm": adj_e}
    return out


def curve_rows(summary: Summary) -> dict[str, Table]:
    """Each variant's seed-mean smoothed return and its band, for DVC plots (results/curves/)."""
    out = {}
    for name, v in summary.variants.items():
        half = v.half if v.half is not None else np.full_like(v.mean, np.nan)
        rows = [[e, num(m), num(m - h) if h == h else "", num(m + h) if h == h else ""]
                for e, (m, h) in enumerate(zip(v.mean, half))]
        out[name] = Table(name, [], [], ["episode", "return_smoothed_mean", "ci_low", "ci_high"], rows)
    return out


def _agg_json(a: Aggregate, seeds: int) -> dict[str, Any]:
    keys = ("iqm", "iqm_ci_low", "iqm_ci_high", "mean", "mean_ci_low", "mean_ci_high")
    return {"seeds": seeds, **dict(zip(keys, _agg_csv(a)))}


def metrics(summary: Summary) -> dict[str, Any]:
    """metrics.json: [algo][group][measure] -> {"variants": {shaping: IQM, mean, CIs, seeds},
    "improvement": {shaping: P(improvement) over the baseline, its CI, verdict, seeds}, and for the primary measure
    "versus": {shaping: {other algorithm: the same for this algorithm against that one}}}."""
    out: dict[str, Any] = {}
    for s in summary.scores:
        for name, v in summary.variants.items():
            entry = out.setdefault(v.algo, {}).setdefault(s.group, {}).setdefault(
                s.measure.key, {"variants": {}, "improvement": {}})
            entry["variants"][v.shaping] = _agg_json(s.aggregates[name], len(v.runs))
    return add_comparisons(out, summary.comparisons)


def add_comparisons(out: dict[str, Any], comparisons: list[Comparison]) -> dict[str, Any]:
    """Each comparison into metrics.json's [algo][group][measure] entry (which must exist): "improvement" for a
    shaping's question, "versus" for an algorithm's; recount puts a committed report's recomputed ones back so."""
    for c in comparisons:
        q = c.question
        entry = out[q.treatment if c.family == ALGORITHM else q.subject][c.group][c.measure.key]
        if c.family == ALGORITHM:  # [algo][group][measure]["versus"][shaping][other algo]
            entry.setdefault("versus", {}).setdefault(q.subject, {})[q.control] = _comparison_json(c)
        else:
            entry["improvement"][q.treatment] = _comparison_json(c)
    return out


def _comparison_json(c: Comparison) -> dict[str, Any]:
    ci = c.improvement.ci or (None, None)
    adj_d, adj_e = p_adjusted(c)
    return {
        "p": num(c.improvement.p), "p_ci_low": num(ci[0]), "p_ci_high": num(ci[1]),
        "family": c.family, "verdict": verdict_value(c), "seeds_needed": c.seeds_needed,
        "seeds_assured": c.seeds_assured,
        "seeds_shaped": c.seeds[0], "seeds_unshaped": c.seeds[1],
        "mean_diff": num(c.test.mean_diff), "median_diff": num(c.test.median_diff), "shift": num(c.shift),
        "p_mean": num(c.test.p_mean), "p_mean_holm": num(c.p_mean_adj),
        "shift_ci_low": num(c.shift_ci[0]), "shift_ci_high": num(c.shift_ci[1]), "margin": num(c.margin),
        "p_difference": num(c.test.p_difference), "p_difference_holm": adj_d,
        "p_equivalence": num(c.test.p_equivalence), "p_equivalence_holm": adj_e,
    }


def write_metrics(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")  # strict JSON
