"""A contrast report: one matrix trained as two experiments that differ in one config key, read with the report's
own verdicts.

    python -m pipeline.report experiment=lidar_layout

`report.contrast: {key: env.lidar.layout, baseline: lidar_uniform, treatment: lidar_gazebo}` names the key and the
two experiments (the arms), each trained and evaluated on report.matrix first. Their runs must differ in that key
and in nothing else but the seed (checked from each run's config.yaml and eval.json, as a pooled report's sources
are). Per variant of the matrix the treatment's per-seed values are tested against the baseline's exactly as
shaping is in the main report (pipeline/report/hypotheses.py): the primary question (report.verdict.primary)
under Holm over the variants, every other measure a secondary family of its own, "equivalent within ±δ" by the
declared margins, the seeds an undecided question would need. It writes report.md, metrics.json and results/
(verdict tables, per-seed values) into report.out_dir and logs them as an MLflow run named "report".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from envs.config import require, to_dict
from pipeline.cells import Cell, cells, with_values
from pipeline.report import stats, tables
from pipeline.report.inputs import SeedRun, load, run_value, validate
from pipeline.report.measures import Measure, group_label, margin_text, measure
from pipeline.report.summary import PRIMARY, SECONDARY, Comparison, Summary, compare, family, measure_groups

ARMS = ("baseline", "treatment")


def arms(cfg: DictConfig) -> tuple[str, str, str]:
    """report.contrast checked: (key, baseline experiment, treatment experiment)."""
    c = OmegaConf.select(cfg, "report.contrast")
    spec = to_dict(c) if c is not None else None
    ok = isinstance(spec, dict) and set(spec) == {"key", *ARMS} and all(isinstance(v, str) and v for v in spec.values())
    require(ok, "report.contrast", spec, "must be {key: <dotted config key>, baseline: <experiment>, "
            "treatment: <experiment>}")
    require(spec["baseline"] != spec["treatment"], "report.contrast.treatment", spec["treatment"],
            "must be another experiment than the baseline")
    return spec["key"], spec["baseline"], spec["treatment"]


def arm_cells(cfg: DictConfig, experiment: str) -> list[Cell]:
    """report.matrix's cells as `experiment` trained and evaluated them (its run dirs)."""
    return cells(with_values(cfg, {"experiment_name": experiment, "report.sources": None}))


def _check_values(key: str, by_arm: dict[str, list[Cell]]) -> tuple[Any, Any]:
    """The key's value in each arm: one value per arm, and two different ones (else there is nothing to contrast)."""
    values = {}
    for arm, cs in by_arm.items():
        seen = {repr(run_value(c, key)) for c in cs}
        require(len(seen) == 1, "report.contrast.key", key, f"has {len(seen)} values among {arm}'s runs "
                f"({', '.join(sorted(seen))}); an arm's runs must share one")
        values[arm] = run_value(cs[0], key)
    require(values["baseline"] != values["treatment"], "report.contrast.key", key,
            f"is {values['baseline']!r} in both arms; the two experiments must differ in it")
    return values["baseline"], values["treatment"]


Scores = list[tuple[str, Measure, dict[tuple[str, str], np.ndarray], dict[tuple[str, str], stats.Aggregate]]]
"""Per (group, measure): per-seed values and aggregates keyed (variant, arm), arm one of ARMS."""


def summarise(cfg: DictConfig, runs: dict[str, list[SeedRun]], names: tuple[str, str]) -> tuple[Summary, Scores]:
    """Per variant, group and measure: both arms' per-seed values and aggregates, and the treatment's comparison
    with the baseline, decided by family (the primaries under Holm over the variants, the secondaries apart)."""
    r = cfg.report
    conf, reps, seed = float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    treated, base = names
    everything = runs["baseline"] + runs["treatment"]
    variants = list(dict.fromkeys(x.cell.variant for x in everything))
    label = {"baseline": base, "treatment": treated}
    values, comparisons = {}, []
    scores: Scores = []
    for group, measures in measure_groups(everything).items():
        for m in measures:
            per, aggs = {}, {}
            for v in variants:
                for arm in ARMS:
                    x = np.array([m.per_seed(s, group) for s in runs[arm] if s.cell.variant == v])
                    per[(v, arm)] = values[(group, m.key, v, arm)] = x
                    # "<variant> <arm's name>" seeds the aggregate's resampling
                    aggs[(v, arm)] = stats.aggregate(x, reps, conf, seed, f"{v} {label[arm]}", group, m.key)
            scores.append((group, m, per, aggs))
            for v in variants:
                comparisons.append(compare(cfg, v, treated, group, m, per[(v, "treatment")], per[(v, "baseline")],
                                           aggs[(v, "treatment")], aggs[(v, "baseline")],
                                           (f"{v} {treated}", f"{v} {base}")))

    def xy(c: Comparison) -> tuple[np.ndarray, np.ndarray]:
        return values[(c.group, c.measure.key, c.algo, "treatment")], values[(c.group, c.measure.key, c.algo, "baseline")]

    decided = {(c.algo, c.group, c.measure.key): c for f in (PRIMARY, SECONDARY)
               for c in family(cfg, comparisons, xy, f)}
    comparisons = [decided[(c.algo, c.group, c.measure.key)] for c in comparisons]
    return Summary({}, {}, [], comparisons, min(x.span for x in everything), float(r.verdict.alpha)), scores


def _means_table(scores: Scores, names: tuple[str, str], confidence: float) -> tables.Table:
    treated, base = names
    rows, csv_rows = [], []
    for group, m, per, aggs in scores:
        for v in dict.fromkeys(v for v, _ in per):
            b, t = aggs[(v, "baseline")], aggs[(v, "treatment")]
            rows.append([v, f"{m.label} {group_label(group)}",
                         f"{m.value(b.mean)} {tables.fmt_ci(b.mean_ci, m.value)}",
                         f"{m.value(t.mean)} {tables.fmt_ci(t.mean_ci, m.value)}", f"{len(per[(v, 'baseline')])}"])
            csv_rows.append([v, group, m.key, tables.num(b.mean), tables.num(b.iqm), tables.num(t.mean),
                             tables.num(t.iqm), len(per[(v, "baseline")]), len(per[(v, "treatment")])])
    return tables.Table(
        "means",
        ["variant", "measure", f"{base}: mean [{int(100 * confidence)}% CI]",
         f"{treated}: mean [{int(100 * confidence)}% CI]", "seeds a side"],
        rows, ["variant", "group", "measure", f"mean_{base}", f"iqm_{base}", f"mean_{treated}", f"iqm_{treated}",
               f"seeds_{base}", f"seeds_{treated}"], csv_rows)


def _seed_table(runs: dict[str, list[SeedRun]], scores: Scores, names: tuple[str, str]) -> tables.Table:
    label = dict(zip(ARMS, names[::-1], strict=True))
    rows = []
    for group, m, per, _ in scores:
        for arm in ARMS:
            for (v, a), x in per.items():
                if a == arm:
                    seeds = [s.cell.seed for s in runs[arm] if s.cell.variant == v]
                    rows += [[v, label[arm], s, group, m.key, tables.num(float(val))]
                             for s, val in zip(seeds, x, strict=True)]
    return tables.Table("seeds", [], [], ["variant", "arm", "seed", "group", "measure", "value"], rows)


def _markdown(cfg: DictConfig, key: str, experiments: tuple[str, str], values: tuple[Any, Any],
              summary: Summary, t: dict[str, tables.Table], seeds: list[int]) -> str:
    def table(tb: tables.Table) -> str:
        lines = ["| " + " | ".join(tb.header) + " |", "|" + "---|" * len(tb.header)]
        return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in tb.rows])

    v = cfg.report.verdict
    p = f"{measure(str(v.primary.measure)).label} {group_label(str(v.primary.group))}"
    base, treated = (f"`{key}={val}` (experiment `{e}`)" for val, e in zip(values, experiments, strict=True))
    margins = "\n".join(f"- {measure(k).label}: ±{margin_text(measure(k), float(m.delta))}: {m.why}"
                        for k, m in v.margins.items())
    return f"""# lyapnav contrast report: experiment `{cfg.experiment_name}`

Does `{key}` change the results? Baseline {base}, treatment {treated}: report.matrix
(variants {", ".join(f"`{x}`" for x in dict.fromkeys(c.algo for c in summary.comparisons))}) trained and evaluated in
each, seeds {seeds}, {summary.episodes} training episodes each. The two arms' runs were checked to differ in
`{key}` and in nothing else but the seed.

Each question is decided as the main report decides shaping (pipeline/report/hypotheses.py): the treatment's
per-seed values against the baseline's, the exact two-sided Mann-Whitney permutation test for a difference, two
one-sided rank tests at the margin (TOST) for equivalence, Holm's step-down at family-wise
{tables.pct(summary.alpha)} per family. **Primary** (declared in `report.verdict.primary`): {p}, one question per
variant; every other measure is **secondary and exploratory**, a family of its own. Margins:

{margins}

## Primary

{table(t["primary"])}

## Secondary (exploratory)

{table(t["secondary"])}

## Means over seeds

{table(t["means"])}

Tables as CSV in results/ (verdicts_primary.csv, verdicts_secondary.csv, means.csv, seeds.csv).
"""


def run(cfg: DictConfig) -> tuple[Path, dict[str, Any], Any]:
    """Check both arms, decide every question; returns (out dir, metrics.json's content, a writer of the report
    into a folder) for pipeline.report's staged write."""
    key, base, treat = arms(cfg)
    by_arm = {"baseline": arm_cells(cfg, base), "treatment": arm_cells(cfg, treat)}
    seeds = {arm: sorted(c.seed for c in cs) for arm, cs in by_arm.items()}
    require(seeds["baseline"] == seeds["treatment"], "report.contrast", to_dict(cfg.report.contrast),
            f"its arms hold seeds {seeds['baseline']} and {seeds['treatment']}; a contrast needs the same seeds")
    validate(cfg, by_arm["baseline"] + by_arm["treatment"], differ_in=key)
    values = _check_values(key, by_arm)
    names = (str(values[1]), str(values[0]))  # (treatment, baseline) as the tables name them
    require(names[0] != names[1], "report.contrast.key", key, f"reads {names[0]!r} in both arms once written out")
    loaded = load(cfg, by_arm["baseline"] + by_arm["treatment"])
    runs = {"baseline": loaded[: len(by_arm["baseline"])], "treatment": loaded[len(by_arm["baseline"]):]}
    summary, scores = summarise(cfg, runs, names)
    conf = float(cfg.report.confidence)
    t = {f: tables.verdict_table(summary, f, conf, arms=names) for f in (PRIMARY, SECONDARY)}
    t["means"] = _means_table(scores, names, conf)
    t["seeds"] = _seed_table(runs, scores, names)
    metrics = {"contrast": {"key": key, "baseline": names[1], "treatment": names[0]},
               "verdicts": {f"{c.algo}/{c.group}/{c.measure.key}": {
                   "family": c.family, "verdict": tables.verdict_text(c, names[0]), "shift": tables.num(c.shift),
                   "p_difference_holm": tables.num(c.p_difference_adj),
                   "p_equivalence_holm": tables.num(c.p_equivalence_adj)} for c in summary.comparisons}}

    def write(folder: Path) -> None:
        res = folder / "results"
        res.mkdir(parents=True)
        for table in t.values():
            table.write_csv(res)
        tables.write_metrics(folder / "metrics.json", metrics)
        (folder / "report.md").write_text(_markdown(cfg, key, (base, treat), values, summary, t, seeds["baseline"]))

    return Path(cfg.report.out_dir), metrics, write
