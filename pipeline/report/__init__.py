"""Stage report: does shaping help? rliable statistics over seeds, the paper's reward curves and Table 2.

    python -m pipeline.report [experiment=smoke]

For every cell of report.matrix (algo x shaping x seed) it reads the train run's episodes.csv and the
evaluation's eval.json, and writes into report.out_dir (default reports/): report.md, metrics.json (for
`dvc metrics show`) and results/ (figures, CSV tables, the curve series DVC plots). Then it logs them as the
artifacts of an MLflow run named "report". The same inputs give the same bytes.

Modules: inputs (cells, episodes.csv, eval.json), measures (the MEASURES table and labels), stats (thin
over rliable), summary (all the numbers), figures, tables (CSV, metrics.json), markdown (report.md from
report.md.j2), mlflow_log.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from pipeline.report import figures, markdown, tables
from pipeline.cells import cells
from pipeline.report.inputs import load, validate
from pipeline.report.measures import PAPER_FIGURES, group_label, label
from pipeline.report.mlflow_log import log_report
from pipeline.report.summary import Summary, summarise

__all__ = ["cells", "run", "write_report"]

GROUP_TEXT = {
    "eval": "IQM (the mean of the middle 50% of seeds) and mean over seeds, each with its {conf}% stratified "
    "bootstrap CI over seeds. SPL: success weighted by (straight-line distance to the goal circle) / "
    "max(path length, that distance).",
    "train": "Each seed's learning curve is normalised by the task's reward, z_e = (R_e - ({floor:g})) / "
    "({ref:g} - ({floor:g})): the collision penalty is 0 and one goal's pay above it is 1, fixed by "
    "`env.reward` rather than by these runs, so reports on other seeds share the scale. Its AUC is the "
    "mean of z_e over the first {span} episodes (the span every run has). IQM and mean over seeds with {conf}% "
    "stratified bootstrap CIs.",
}


def _groups(cfg: DictConfig, summary: Summary, runs) -> list[dict[str, Any]]:
    conf, scale = int(100 * float(cfg.report.confidence)), runs[0].reward
    out = []
    for group, measures in summary.groups.items():
        kind = measures[0].group
        text = GROUP_TEXT[kind].format(conf=conf, floor=scale.floor, ref=scale.reference,
                                       span=summary.episodes)
        title = "Training return" if kind == "train" else f"Evaluation {group_label(group)}"
        table = tables.scores_table(summary, group)
        out.append({"name": group, "title": title, "text": text, "table": table})
    return out


def write_report(cfg: DictConfig, summary: Summary, runs, out: Path) -> dict[str, Any]:
    """report.md, metrics.json and results/ into `out`; returns metrics.json's content."""
    r = cfg.report
    window, conf, reps, seed = int(r.window), float(r.confidence), int(r.rliable.reps), int(r.rliable.seed)
    res = out / "results"
    (res / "curves").mkdir(parents=True)

    # the paper's panels and all variants share one y range
    ylim = figures.curve_ylim(summary.variants)
    panels = []
    for algo, shaping, fig_no in PAPER_FIGURES:
        v = summary.variants.get(f"{algo}-{shaping}")
        if v is not None:
            p = {"title": f"{label(algo, shaping)} (paper Fig. {fig_no})",
                 "file": f"reward_{algo}_{'with_rs' if shaping == 'lyapunov' else 'wo_rs'}.png"}
            figures.reward_panel(v, p["title"], res / p["file"], window, conf, ylim)
            panels.append(p)
    figures.reward_all(summary.variants, res / "reward_all.png", window, conf, ylim)
    for group in summary.groups:
        figures.aggregates(summary, group, res / f"aggregates_{group}.png", conf)
        figures.profiles(summary, group, res / f"profiles_{group}.png", reps, conf, seed)
    figures.improvement(summary.comparisons, res / "improvement.png", summary.verdict_level)

    groups = _groups(cfg, summary, runs)
    verdicts, table2 = tables.verdict_table(summary, conf), tables.table2(summary, conf)
    general = tables.generalisation(summary, str(runs[0].eval.get("world", cfg.env.name)))
    for t in (verdicts, table2, *(g["table"] for g in groups), *([general] if general else [])):
        t.write_csv(res)
    for t in tables.curve_rows(summary).values():
        t.write_csv(res / "curves")
    # the first seed's trajectories of each variant, one figure per start mode (evaluate's trajectories_<start>.png)
    eval_starts = [g for g, ms in summary.groups.items() if ms[0].group == "eval"]
    trajectories = []
    for name, v in summary.variants.items():
        for start in eval_starts:
            shutil.copyfile(v.runs[0].cell.eval_dir / f"trajectories_{start}.png",
                            res / f"trajectories_{name}_{start}.png")
            trajectories.append({"file": f"trajectories_{name}_{start}.png", "variant": name,
                                 "label": group_label(start)})
    world = Path(cfg.build_world.figure)
    if world.is_file():
        shutil.copyfile(world, res / "world.png")

    metrics = tables.metrics(summary)
    tables.write_metrics(out / "metrics.json", metrics)
    starts = [{"label": group_label(g), "episodes": int(runs[0].eval["starts"][g]["episodes"])}
              for g, ms in summary.groups.items() if ms[0].group == "eval"]
    (out / "report.md").write_text(markdown.render({
        "experiment": cfg.experiment_name,
        "variants": ", ".join(f"`{n}`" for n in summary.variants),
        "seeds": sorted({s for v in summary.variants.values() for s in v.seeds}),
        "episodes": summary.episodes,
        "reward": cfg.env.reward.name,
        "starts": starts,
        "world": world.is_file(),
        "confidence_pct": int(100 * conf),
        "verdict_pct": tables.pct(summary.verdict_level),
        "comparisons": len(summary.comparisons),
        "familywise": bool(cfg.report.verdict.familywise),
        "verdict_reps": int(cfg.report.verdict.reps),
        "reps": reps,
        "window": window,
        "verdicts": verdicts,
        "generalisation": general,
        "groups": groups,
        "panels": panels,
        "table2": table2,
        "trajectories": trajectories,
    }))
    return metrics


def run(cfg: DictConfig) -> dict[str, Any]:
    """Aggregate report.matrix's runs of this experiment into report.out_dir and an MLflow run."""
    matrix = cells(cfg)
    validate(cfg, matrix)
    runs = load(cfg, matrix)
    summary = summarise(cfg, runs)
    out = Path(cfg.report.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # write everything beside the target, then swap it in: an error leaves the previous report whole
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        staged = Path(tmp)
        metrics = write_report(cfg, summary, runs, staged)
        if (out / "results").exists():
            shutil.rmtree(out / "results")
        shutil.move(str(staged / "results"), out / "results")
        for f in ("metrics.json", "report.md"):
            os.replace(staged / f, out / f)
    return {"report": str(out / "report.md"), "variants": sorted(summary.variants), **log_report(cfg, out, metrics)}
