"""Render a decided summary (pipeline/report/verdicts.py) into a report folder: report.md from its template
(templates/report.md.j2 or contrast.md.j2, sharing macros.md.j2), metrics.json and results/ (CSV tables, and for
the main report its figures and curve series). One writer per kind of arms specification (pipeline/report/arms.py)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from pipeline.cells import sources
from pipeline.report import design, failing, figures, markdown, tables
from pipeline.report.arms import CONTRAST, SHAPING
from pipeline.report.inputs import SeedRun
from pipeline.report.measures import MEASURES, PAPER_FIGURES, group_label, label, margin_text, measure
from pipeline.report.summary import ALGORITHM, PRIMARY, SECONDARY, Summary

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


def shaping_report(cfg: DictConfig, summary: Summary, runs: list[SeedRun], out: Path) -> dict[str, Any]:
    """The main (pooled, sequential) report: report.md, metrics.json and results/ (figures, tables, curves) into
    `out`; returns metrics.json's content."""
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
    figures.improvement([c for c in summary.comparisons if c.family != ALGORITHM], res / "improvement.png", conf)

    groups = _groups(cfg, summary, runs)
    verdicts, verdict_tables = shaping_verdicts(cfg, summary, str(runs[0].eval.get("world", cfg.env.name)))
    table2 = tables.table2(summary, conf)
    per_seed = tables.seed_values(summary)
    for t in (*verdict_tables, table2, per_seed, *(g["table"] for g in groups)):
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
    (out / "report.md").write_text(markdown.render("report.md.j2", {
        "experiment": cfg.experiment_name,
        "design": design.context(cfg, len(runs)),
        "variants": ", ".join(f"`{n}`" for n in summary.variants),
        "seeds": sorted({s for v in summary.variants.values() for s in v.seeds}),
        "episodes": summary.episodes,
        "reward": cfg.env.reward.name,
        "starts": starts,
        "world": world.is_file(),
        **verdicts,
        "reps": reps,
        "window": window,
        "groups": groups,
        "panels": panels,
        "table2": table2,
        "trajectories": trajectories,
        "sources": [{"experiment": e, "seeds": seeds} for e, seeds in sources(cfg)] if cfg.report.sources else [],
    }))
    return metrics


def shaping_verdicts(cfg: DictConfig, summary: Summary, train_world: str) -> tuple[dict[str, Any], list[tables.Table]]:
    """The main report's verdict part: its template's context (templates/shaping_verdicts.md.j2, every family's
    table, seeds that fail, generalisation) and the tables it writes to results/. Only per-seed values and the
    decided comparisons go in, so recount renders the same part from a committed report's seeds.csv."""
    conf = float(cfg.report.confidence)
    primary, secondary, versus = (tables.verdict_table(summary, f, conf) for f in (PRIMARY, SECONDARY, ALGORITHM))
    general = tables.generalisation(summary, train_world)
    failing_table = tables.failing_seeds(summary, cfg)
    context = {
        "confidence_pct": int(100 * conf),
        "alpha_pct": tables.pct(summary.alpha),
        "primary": {"measure": measure(str(cfg.report.verdict.primary.measure)).label,
                    "group": group_label(str(cfg.report.verdict.primary.group)),
                    "questions": sum(c.family == PRIMARY for c in summary.comparisons)},
        "secondaries": sum(c.family == SECONDARY for c in summary.comparisons),
        "algorithm_table": versus if versus.rows else None,
        "failing_table": failing_table,
        "failing": _failing(cfg, "variant"),
        "margins": _margins(cfg, [m.key for m in MEASURES if m.key in cfg.report.verdict.margins]),
        "power": cfg.report.verdict.power,
        "power_pct": tables.pct(summary.power_target),
        "primary_table": primary,
        "secondary_table": secondary,
        "generalisation": general,
        "sequential": summary.spec.sequential,
    }
    return context, [primary, secondary, *([versus] if versus.rows else []), failing_table, *([general] if general else [])]


def _margins(cfg: DictConfig, keys) -> list[dict[str, str]]:
    v = cfg.report.verdict
    return [{"label": measure(k).label, "delta": margin_text(measure(k), float(v.margins[k].delta)),
             "why": v.margins[k].why} for k in keys]


def _primary(cfg: DictConfig) -> str:
    p = cfg.report.verdict.primary
    return f"{measure(str(p.measure)).label} {group_label(str(p.group))}"


def _failing(cfg: DictConfig, arm: str) -> dict[str, Any]:
    """The seeds-that-fail section's text values (templates/macros.md.j2, failing)."""
    f, p = cfg.report.failing, cfg.report.verdict.primary
    m = measure(str(p.measure))
    return {"arm": arm, "primary": _primary(cfg), "side": "below" if m.higher_is_better else "above",
            "below": m.value(float(f.below)), "confidence_pct": tables.pct(float(cfg.report.confidence)),
            "content": tables.pct(float(f.content)), "level": tables.pct(float(f.confidence)),
            "needed": failing.seeds_for(float(f.content), float(f.confidence))}


def contrast_report(cfg: DictConfig, summary: Summary, runs: list[SeedRun], out: Path) -> dict[str, Any]:
    """A contrast report: report.md, metrics.json and results/ (verdict tables, means, per-seed values) into `out`;
    returns metrics.json's content."""
    conf, c = float(cfg.report.confidence), summary.spec.contrast
    verdicts, verdict_tables = contrast_verdicts(cfg, summary)
    means, per_seed = tables.contrast_means(summary, conf), tables.contrast_seeds(summary)
    metrics = tables.contrast_metrics(summary)
    res = out / "results"
    res.mkdir(parents=True)
    for table in (*verdict_tables, means, per_seed):
        table.write_csv(res)
    tables.write_metrics(out / "metrics.json", metrics)
    base, treated = (f"`{c.key}={val}` (experiment `{e}`)" for val, e in zip(c.values, c.experiments, strict=True))
    (out / "report.md").write_text(markdown.render("contrast.md.j2", {
        "experiment": cfg.experiment_name,
        "design": design.context(cfg, len(runs)),
        "key": c.key,
        "baseline": base,
        "treatment": treated,
        "variants": ", ".join(f"`{q.subject}`" for q in summary.spec.questions),
        # every baseline cell's seed, as the arms' seed check lists them
        "seeds": sorted(s for q in summary.spec.questions for s in summary.variants[q.baseline].seeds),
        "episodes": summary.episodes,
        "alpha_pct": tables.pct(summary.alpha),
        "primary": _primary(cfg),
        "margins": _margins(cfg, list(cfg.report.verdict.margins)),
        "means_table": means,
        **verdicts,
    }))
    return metrics


def contrast_verdicts(cfg: DictConfig, summary: Summary) -> tuple[dict[str, Any], list[tables.Table]]:
    """A contrast report's verdict part: its template's context (templates/contrast_verdicts.md.j2: both families'
    tables, seeds that fail) and the tables it writes to results/ (see shaping_verdicts)."""
    conf = float(cfg.report.confidence)
    primary, secondary = (tables.verdict_table(summary, f, conf) for f in (PRIMARY, SECONDARY))
    failing_table = tables.failing_seeds(summary, cfg)
    context = {"primary_table": primary, "secondary_table": secondary, "failing_table": failing_table,
               "failing": _failing(cfg, "arm (a variant in one experiment)")}
    return context, [primary, secondary, failing_table]


WRITERS = {SHAPING: shaping_report, CONTRAST: contrast_report}
"""Arms specification kind -> its writer (cfg, decided summary, runs, folder) -> metrics.json's content."""
