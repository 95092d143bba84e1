"""Stage report: does shaping help? rliable statistics over seeds, the paper's reward curves and Table 2.

    python -m pipeline.report [experiment=smoke]

For every cell of report.matrix (algo x shaping x seed) it reads the train run's episodes.csv and the
evaluation's eval.json, and writes into report.out_dir (default reports/): report.md, metrics.json (for
`dvc metrics show`) and results/ (figures, CSV tables, the curve series DVC plots). Then it logs them as the
artifacts of an MLflow run named "report". The same inputs give the same bytes.

Modules: inputs (cells, episodes.csv, eval.json), measures (the MEASURES table and labels), stats (thin
over rliable), summary (all the numbers), figures, tables (CSV, metrics.json), markdown (report.md from
report.md.j2), mlflow_log; contrast: with report.contrast, the same verdicts between two experiments that differ
in one config key, instead of between shapings.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from envs.config import to_dict

from pipeline.report import contrast, figures, markdown, tables
from pipeline.cells import cells, sources
from pipeline.report.inputs import load, validate
from pipeline.report.measures import MEASURES, PAPER_FIGURES, group_label, label, margin_text, measure
from pipeline.report.mlflow_log import log_report
from pipeline.report.summary import PRIMARY, SECONDARY, Summary, summarise
from pipeline.atomic import STAGING, staged
from pipeline.tracking import check_uri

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


def picked_seeds(cfg: DictConfig, summary: Summary) -> dict[str, tuple[int, int]]:
    """Per variant, the indices of its median and its worst run by the primary measure (the lower median of an
    even count; ties by seed order), so the trajectories show a typical seed and how the failing ones fail."""
    p = cfg.report.verdict.primary
    s = next(s for s in summary.scores if s.group == str(p.group) and s.measure.key == str(p.measure))
    out = {}
    for name, x in s.values.items():
        sign = 1.0 if s.measure.higher_is_better else -1.0
        order = sorted(range(len(x)), key=lambda i: (sign * x[i], i))  # worst first
        out[name] = (order[(len(x) - 1) // 2], order[0])
    return out


def _trajectories(cfg: DictConfig, summary: Summary, res: Path) -> list[dict[str, Any]]:
    """evaluate's figures of each variant's median seed (trajectories_<start>.png: its first episodes) and worst
    seed (failures_<start>.png: its failed episodes, collisions marked; its first episodes if it never failed)."""
    eval_starts = [g for g, ms in summary.groups.items() if ms[0].group == "eval"]
    out = []
    for name, (median, worst) in picked_seeds(cfg, summary).items():
        v = summary.variants[name]
        for start in eval_starts:
            for role, i in (("median", median), ("worst", worst)):
                run = v.runs[i]
                src = run.cell.eval_dir / f"failures_{start}.png"
                if role == "median" or not src.is_file():
                    src = run.cell.eval_dir / f"trajectories_{start}.png"
                file = f"trajectories_{name}_{start}_{role}.png"
                shutil.copyfile(src, res / file)
                what = "its failed episodes" if src.name.startswith("failures") else "its first episodes"
                out.append({"file": file, "variant": name, "label": group_label(start),
                            "caption": f"{role} seed by the primary measure: seed {run.cell.seed}, {what}"})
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
    figures.improvement(summary.comparisons, res / "improvement.png", conf)

    groups = _groups(cfg, summary, runs)
    primary, secondary = (tables.verdict_table(summary, f, conf) for f in (PRIMARY, SECONDARY))
    table2 = tables.table2(summary, conf)
    general = tables.generalisation(summary, str(runs[0].eval.get("world", cfg.env.name)))
    per_seed = tables.seed_values(summary)
    for t in (primary, secondary, table2, per_seed, *(g["table"] for g in groups), *([general] if general else [])):
        t.write_csv(res)
    for t in tables.curve_rows(summary).values():
        t.write_csv(res / "curves")
    trajectories = _trajectories(cfg, summary, res)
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
        "alpha_pct": tables.pct(summary.alpha),
        "primary": {"measure": measure(str(cfg.report.verdict.primary.measure)).label,
                    "group": group_label(str(cfg.report.verdict.primary.group)),
                    "questions": sum(c.family == PRIMARY for c in summary.comparisons)},
        "secondaries": sum(c.family == SECONDARY for c in summary.comparisons),
        "margins": [{"label": m.label, "delta": margin_text(m, float(cfg.report.verdict.margins[m.key].delta)),
                     "why": cfg.report.verdict.margins[m.key].why}
                    for m in MEASURES if m.key in cfg.report.verdict.margins],
        "power": cfg.report.verdict.power,
        "reps": reps,
        "window": window,
        "primary_table": primary,
        "secondary_table": secondary,
        "generalisation": general,
        "groups": groups,
        "panels": panels,
        "table2": table2,
        "trajectories": trajectories,
        "sequential": to_dict(cfg.report.sequential) if cfg.report.sequential else None,
        "sources": [{"experiment": e, "seeds": seeds} for e, seeds in sources(cfg)] if cfg.report.sources else [],
    }))
    return metrics


def run(cfg: DictConfig) -> dict[str, Any]:
    """Aggregate report.matrix's runs of this experiment (or, with report.contrast, of its two arms) into
    report.out_dir and an MLflow run."""
    check_uri(cfg.tracking.uri)  # first: a damaged store is named as such, whatever else is missing
    if OmegaConf.select(cfg, "report.contrast") is not None:
        out, metrics, write = contrast.run(cfg)
        _swap_in(out, write)
        return {"report": str(out / "report.md"), **log_report(cfg, out, metrics)}
    matrix = cells(cfg)
    validate(cfg, matrix)
    runs = load(cfg, matrix)
    summary = summarise(cfg, runs)
    out = Path(cfg.report.out_dir)
    metrics: dict[str, Any] = {}

    def write(folder: Path) -> None:
        metrics.update(write_report(cfg, summary, runs, folder))

    _swap_in(out, write)
    return {"report": str(out / "report.md"), "variants": sorted(summary.variants), **log_report(cfg, out, metrics)}


def _swap_in(out: Path, write) -> None:
    """`write(folder)` fills a staging folder beside `out`, then its report.md, metrics.json and results/ replace
    out's: an error leaves the previous report whole."""
    out.mkdir(parents=True, exist_ok=True)
    for left in out.glob(f"{STAGING}*"):  # a killed report's staging folder (ours by its name)
        shutil.rmtree(left, ignore_errors=True)
    # write everything beside the target, then swap it in: an error leaves the previous report whole
    with staged(out) as tmp:
        write(tmp)
