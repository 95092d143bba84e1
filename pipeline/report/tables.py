"""The report's tables as data (a header and rows), written as CSV and read by the markdown template,
and metrics.json: every number rounded to 6 digits, structured per algorithm, group and measure."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.report.measures import GROUP_LABELS, PAPER_TABLE2, algo_label, group_label, label, split_group
from pipeline.report.stats import Aggregate
from pipeline.report.summary import Summary


@dataclass(frozen=True)
class Table:
    """One table: markdown cells (formatted) and CSV cells (numbers), over the same rows."""

    name: str
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str]
    csv_rows: list[list[Any]]

    def write_csv(self, folder: Path) -> None:
        with open(folder / f"{self.name}.csv", "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.csv_header)
            w.writerows(self.csv_rows)


def num(x: float | None, digits: int = 6) -> float | None:
    return None if x is None else round(float(x), digits)


def fmt_ci(ci: tuple[float, float] | None, fmt) -> str:
    return "n/a (1 seed)" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]"


def _seeds(n: tuple[int, int]) -> str:
    return f"{n[0]} vs {n[1]}"


def _verdict(c) -> str:
    """A comparison's verdict with its seed counts, and why there is none when they are too few for the level."""
    few = "" if c.resolvable else ", too few for any verdict at this level"
    return f"{c.verdict} ({_seeds(c.seeds)} seeds{few})"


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


def verdict_table(summary: Summary, confidence: float) -> Table:
    """Each shaping against the baseline: P(improvement) [CI], IQM difference, verdict and seeds."""
    rows, csv_rows = [], []
    for c in summary.comparisons:
        imp, m = c.improvement, c.measure
        rows.append([algo_label(c.algo), f"{c.shaping} vs none", f"{m.label} {group_label(c.group)}",
                     f"{imp.p:.2f} {fmt_ci(imp.ci, '{:.2f}'.format)}", m.diff(c.iqm_diff),
                     _verdict(c)])
        csv_rows.append([c.algo, c.shaping, c.group, m.key, num(imp.p),
                         *(num(x) for x in imp.ci or (None, None)), num(c.iqm_diff), c.verdict, *c.seeds])
    return Table(
        "verdicts",
        ["algorithm", "shaping", "measure", f"P(improvement) [{pct(summary.verdict_level)} CI]",
         "IQM shaped - unshaped", "verdict (seeds shaped vs unshaped)"],
        rows,
        ["algo", "shaping", "group", "measure", "p_improvement", "p_ci_low", "p_ci_high", "iqm_diff",
         "verdict", "seeds_shaped", "seeds_unshaped"],
        csv_rows,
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
    verdicts = {(c.group, c.measure.key, c.algo, c.shaping): c for c in summary.comparisons}
    rows, csv_rows = [], []
    for g in groups:
        start, world = split_group(g)
        for name, v in summary.variants.items():
            row = [train_world, world or f"{train_world} (trained in)", GROUP_LABELS.get(start, start),
                   label(v.algo, v.shaping), str(len(v.runs))]
            crow: list[Any] = [train_world, world or train_world, start, name, len(v.runs)]
            for k in keys:
                s = scores[(g, k)]
                a, f = s.aggregates[name], s.measure.value
                row.append(f"{f(a.iqm)} {fmt_ci(a.iqm_ci, f)}")
                crow += [num(a.iqm), *(num(x) for x in a.iqm_ci or (None, None))]
            c = verdicts.get((g, "success_rate", v.algo, v.shaping))
            row.append("-" if c is None else f"P = {c.improvement.p:.2f}: {_verdict(c)}")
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
    "improvement": {shaping: P(improvement) over the baseline, its CI, verdict, seeds}}."""
    out: dict[str, Any] = {}
    for s in summary.scores:
        for name, v in summary.variants.items():
            entry = out.setdefault(v.algo, {}).setdefault(s.group, {}).setdefault(
                s.measure.key, {"variants": {}, "improvement": {}})
            entry["variants"][v.shaping] = _agg_json(s.aggregates[name], len(v.runs))
    for c in summary.comparisons:
        ci = c.improvement.ci or (None, None)
        out[c.algo][c.group][c.measure.key]["improvement"][c.shaping] = {
            "p": num(c.improvement.p), "p_ci_low": num(ci[0]), "p_ci_high": num(ci[1]),
            "ci_level": num(summary.verdict_level),
            "verdict": c.verdict, "seeds_shaped": c.seeds[0], "seeds_unshaped": c.seeds[1],
            "resolvable": c.resolvable,
        }
    return out


def write_metrics(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
