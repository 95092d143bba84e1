"""Stage report: the paper's reward curves and Table 2, and an evaluation table, from one experiment's runs.

    python -m pipeline.report [experiment=smoke]

For every cell of report.matrix (algo x shaping x seed) it reads the train run's episodes.csv and the
evaluation's eval.json, and writes into report.out_dir (default reports/): report.md, metrics.json (for
`dvc metrics show`) and results/ (figures, tables, the curve series DVC plots). Then it logs them as the
artifacts of an MLflow run named "report" in the experiment's MLflow experiment. Shaping `lyapunov` is the
paper's "with RS", `none` its "w/o RS"; other shapings in the matrix appear in the all-variants figure and
the tables. Every number comes from the inputs and report.*: the same inputs give the same files.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402
from scipy import stats  # noqa: E402

from envs.config import require, to_dict  # noqa: E402
from pipeline.cli import run_stage  # noqa: E402
from pipeline.params import validate_matrix  # noqa: E402
from pipeline.tracking import Tracker, check_uri, flatten, git_commit  # noqa: E402

# the paper's Table 2 (min / max / avg reward), keyed by (algo, shaping)
PAPER_TABLE2 = {
    ("ddpg", "none"): (-1790.45, -360.87, -710.56),
    ("ppo", "none"): (-1407.45, -298.78, -679.43),
    ("ddpg", "lyapunov"): (-1290.22, -177.65, -477.06),
    ("ppo", "lyapunov"): (-1478.23, -155.06, -323.59),
}
# the paper's reward-curve panels, in its LaTeX source order: Fig. 4 (w/o RS) and Fig. 5 (with RS)
PAPER_FIGURES = [
    ("ddpg", "none", "4a"),
    ("ppo", "none", "4b"),
    ("ddpg", "lyapunov", "5a"),
    ("ppo", "lyapunov", "5b"),
]
ALGO_LABELS = {"ppo": "PPO", "ddpg": "DDPG"}
SHAPING_LABELS = {
    "none": "w/o RS",
    "lyapunov": "with RS",
    "lyapunov_value": "with RS on values",
    "potential": "potential-based RS",
}
ALGO_COLOURS = {"ppo": "tab:blue", "ddpg": "tab:orange"}
SHAPING_STYLES = {"none": "--", "lyapunov": "-", "lyapunov_value": ":", "potential": "-."}
# evaluation measures: eval.json key -> (column label, higher is better)
MEASURES = {
    "eval/success_rate": ("success rate", True),
    "eval/collision_rate": ("collision rate", False),
    "eval/spl": ("SPL", True),
}
# how a value and a difference of each measure are written
VALUE_FORMATS = {
    "success rate": "{:.1%}",
    "collision rate": "{:.1%}",
    "SPL": "{:.3f}",
    "average training return": "{:.1f}",
}
DIFF_FORMATS = {
    "success rate": lambda x: f"{100 * x:+.1f} pp",
    "collision rate": lambda x: f"{100 * x:+.1f} pp",
    "SPL": "{:+.3f}".format,
    "average training return": "{:+.1f}".format,
}
# the sign of a difference's interval -> what the report may say
VERDICTS = {
    1: "higher with shaping (the interval excludes 0)",
    -1: "lower with shaping (the interval excludes 0)",
    0: "no difference shown (the interval includes 0)",
}


@dataclass(frozen=True)
class Cell:
    """One run of the matrix: where its training and its evaluation are."""

    algo: str
    shaping: str
    seed: int
    run_dir: Path
    eval_dir: Path

    @property
    def variant(self) -> str:
        return f"{self.algo}-{self.shaping}"


def label(algo: str, shaping: str) -> str:
    """The paper's name of a variant, e.g. "PPO with RS"."""
    return f"{ALGO_LABELS.get(algo, algo)} {SHAPING_LABELS.get(shaping, shaping)}"


def cells(cfg: DictConfig) -> list[Cell]:
    """The matrix's runs, their dirs resolved by the same config rules train and evaluate use."""
    from pipeline.evaluate import default_out_dir

    m = validate_matrix(cfg.report.matrix)
    out = []
    for algo in m["algo"]:
        for shaping in m["shaping"]:
            for seed in m["seed"]:
                # this cell's config: train.run_dir and evaluate.out_dir interpolate algo, shaping and seed
                c = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
                c.algo.name, c.shaping.name, c.seed = algo, shaping, seed
                run_dir = Path(c.train.run_dir)
                eval_dir = Path(c.evaluate.out_dir) if c.evaluate.out_dir else default_out_dir(c, run_dir)
                out.append(Cell(algo, shaping, seed, run_dir, eval_dir))
    return out


def validate(cfg: DictConfig, runs: list[Cell]) -> None:
    """Every check a user can fail, before anything is read in full or written."""
    r = cfg.report
    require(isinstance(r.window, int) and r.window >= 1, "report.window", r.window, "must be an integer >= 1")
    require(0 < r.confidence < 1, "report.confidence", r.confidence, "must be in (0, 1)")
    require(
        isinstance(r.bootstrap.resamples, int) and r.bootstrap.resamples >= 100,
        "report.bootstrap.resamples",
        r.bootstrap.resamples,
        "must be an integer >= 100",
    )
    trained = [c for c in runs if (c.run_dir / "episodes.csv").is_file()]
    require(
        len(trained) > 0,
        "experiment_name",
        cfg.experiment_name,
        f"it has no finished train run of report.matrix (none of {runs[0].run_dir.parent}/"
        f"{{{', '.join(sorted({c.run_dir.name for c in runs}))}}} holds episodes.csv); "
        "train and evaluate them first, e.g. with dvc repro",
    )
    missing = [str(c.run_dir / "episodes.csv") for c in runs if c not in trained]
    missing += [str(c.eval_dir / "eval.json") for c in runs if not (c.eval_dir / "eval.json").is_file()]
    require(
        not missing,
        "report.matrix",
        to_dict(r.matrix),
        f"{len(missing)} of its runs are not trained or evaluated yet "
        f"(first: {missing[0] if missing else ''}); "
        "run them (dvc repro) or narrow the matrix",
    )
    check_uri(cfg.tracking.uri)


def read_returns(run_dir: Path) -> np.ndarray:
    """Episode returns of one train run, in episode order."""
    with open(run_dir / "episodes.csv") as fh:
        rows = sorted(csv.DictReader(fh), key=lambda row: int(row["episode"]))
    return np.array([float(row["return"]) for row in rows])


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average: s_e = mean(x_{max(0, e-W+1)} .. x_e); the first W-1 average what exists."""
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    e = np.arange(1, len(x) + 1)
    start = np.maximum(0, e - window)
    return (c[e] - c[start]) / (e - start)


def seed_band(curves: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean over seeds (rows) and the t half-width t_{(1+c)/2, n-1} * s / sqrt(n); None for one seed."""
    n = curves.shape[0]
    mean = curves.mean(axis=0)
    if n < 2:
        return mean, None
    return mean, stats.t.ppf((1 + confidence) / 2, n - 1) * curves.std(axis=0, ddof=1) / math.sqrt(n)


def _rng(seed: int, *names: str) -> np.random.Generator:
    # one generator per quantity: an interval does not move when another variant joins the matrix
    return np.random.default_rng([seed, *(zlib.crc32(n.encode()) for n in names)])


def bootstrap_ci(
    values: np.ndarray, confidence: float, resamples: int, rng: np.random.Generator
) -> tuple[float, float] | None:
    """Percentile bootstrap interval of the mean over seeds; None for one seed."""
    if len(values) < 2:
        return None
    means = values[rng.integers(0, len(values), (resamples, len(values)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(lo), float(hi)


def bootstrap_diff_ci(
    a: np.ndarray, b: np.ndarray, confidence: float, resamples: int, rng: np.random.Generator
) -> tuple[float, float] | None:
    """Bootstrap interval of mean(a) - mean(b), seeds resampled within each group; None below 2."""
    if len(a) < 2 or len(b) < 2:
        return None
    da = a[rng.integers(0, len(a), (resamples, len(a)))].mean(axis=1)
    db = b[rng.integers(0, len(b), (resamples, len(b)))].mean(axis=1)
    lo, hi = np.quantile(da - db, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(lo), float(hi)


def verdict_sign(ci: tuple[float, float] | None) -> int:
    """+1 when the interval is above 0, -1 below, 0 when it holds 0 (or there is none)."""
    if ci is None:
        return 0
    return 1 if ci[0] > 0 else -1 if ci[1] < 0 else 0


def summarise(cfg: DictConfig, runs: list[Cell]) -> dict[str, Any]:
    """All the report's numbers: curves, Table 2, the evaluation table and the shaping comparison."""
    r = cfg.report
    conf, resamples, bseed = float(r.confidence), int(r.bootstrap.resamples), int(r.bootstrap.seed)
    variants: dict[str, dict[str, Any]] = {}
    for c in runs:
        v = variants.setdefault(c.variant, {"algo": c.algo, "shaping": c.shaping, "cells": []})
        v["cells"].append(c)
    for name, v in variants.items():
        returns = [read_returns(c.run_dir) for c in v["cells"]]
        episodes = min(
            len(x) for x in returns
        )  # equal unless a run was cut short; all seeds over the same span
        per_seed = np.stack([smooth(x[:episodes], int(r.window)) for x in returns])
        mean, half = seed_band(per_seed, conf)
        v.update(
            seeds=[c.seed for c in v["cells"]], episodes=episodes, per_seed=per_seed, mean=mean, half=half
        )
        # Table 2: min / max / avg of the seed-mean smoothed curve; avg's interval over each seed's average
        v["table2"] = {
            "min": float(mean.min()),
            "max": float(mean.max()),
            "avg": float(mean.mean()),
            "avg_ci": bootstrap_ci(per_seed.mean(axis=1), conf, resamples, _rng(bseed, name, "avg")),
        }
        evals = [json.loads((c.eval_dir / "eval.json").read_text()) for c in v["cells"]]
        v["eval_episodes"] = int(evals[0]["eval/episodes"])
        v["eval"] = {}
        for key in MEASURES:
            values = np.array([e[key] for e in evals], dtype=float)
            v["eval"][key] = {
                "values": values,
                "mean": float(values.mean()),
                "ci": bootstrap_ci(values, conf, resamples, _rng(bseed, name, key)),
            }
    effects = []
    for name, v in variants.items():
        base = variants.get(f"{v['algo']}-none")
        if v["shaping"] == "none" or base is None:
            continue
        for key, (measure, higher_better) in MEASURES.items():
            a, b = v["eval"][key]["values"], base["eval"][key]["values"]
            ci = bootstrap_diff_ci(a, b, conf, resamples, _rng(bseed, name, key, "diff"))
            effects.append(
                {
                    "algo": v["algo"],
                    "shaping": v["shaping"],
                    "measure": measure,
                    "key": key,
                    "higher_better": higher_better,
                    "diff": float(a.mean() - b.mean()),
                    "ci": ci,
                    "seeds": (len(a), len(b)),
                }
            )
        a, b = v["per_seed"].mean(axis=1), base["per_seed"].mean(axis=1)
        ci = bootstrap_diff_ci(a, b, conf, resamples, _rng(bseed, name, "avg", "diff"))
        effects.append(
            {
                "algo": v["algo"],
                "shaping": v["shaping"],
                "measure": "average training return",
                "key": "train/return_avg",
                "higher_better": True,
                "diff": float(a.mean() - b.mean()),
                "ci": ci,
                "seeds": (len(a), len(b)),
            }
        )
    return {"variants": variants, "effects": effects}


def _fmt_ci(ci: tuple[float, float] | None, fmt) -> str:
    return "n/a (1 seed)" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]"


def effect_sentence(e: dict[str, Any], confidence: float) -> str:
    """One sentence per comparison, no stronger than its interval."""
    fmt = DIFF_FORMATS[e["measure"]]
    who = f"{ALGO_LABELS.get(e['algo'], e['algo'])}, {e['shaping']} vs none"
    if e["ci"] is None:
        return (
            f"{who}: {e['measure']} differs by {fmt(e['diff'])}, but with {min(e['seeds'])} seed per variant "
            "there is no interval, so no claim is made."
        )
    sign = verdict_sign(e["ci"])
    good = "" if sign == 0 else (" (better)" if (sign > 0) == e["higher_better"] else " (worse)")
    return (
        f"{who}: {e['measure']} {fmt(e['diff'])}, {int(100 * confidence)}% CI [{fmt(e['ci'][0])}, "
        f"{fmt(e['ci'][1])}] over seeds: {VERDICTS[sign]}{good}."
    )


def overall_sentence(effects: list[dict[str, Any]]) -> str:
    """Whether shaping helped, in words the intervals allow."""
    decided = [e for e in effects if e["ci"] is not None and verdict_sign(e["ci"]) != 0]
    better = [e for e in decided if (verdict_sign(e["ci"]) > 0) == e["higher_better"]]
    worse = [e for e in decided if e not in better]
    if not effects:
        return "The matrix has no shaping to compare with shaping `none`, so nothing is said about shaping."
    if all(e["ci"] is None for e in effects):
        return (
            "With one seed per variant no interval exists, so this report makes no claim that shaping helped."
        )
    if not decided:
        return (
            "Every interval includes 0: these seeds do not show that shaping helped, nor that it hurt; "
            "more seeds would be needed to tell."
        )
    name = lambda e: f"{ALGO_LABELS.get(e['algo'], e['algo'])} {e['measure']} ({e['shaping']})"  # noqa: E731
    parts = []
    if better:
        parts.append("shaping did better on " + ", ".join(map(name, better)))
    if worse:
        parts.append("worse on " + ", ".join(map(name, worse)))
    return (
        "Where an interval excludes 0, " + "; ".join(parts) + "; on every other measure these seeds show no "
        "difference. Bootstrap intervals over a handful of seeds are rough, so read these as indications."
    )


def _seeds(n: int) -> str:
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _style(algo: str, shaping: str) -> dict[str, Any]:
    return {"color": ALGO_COLOURS.get(algo, "tab:gray"), "ls": SHAPING_STYLES.get(shaping, "-")}


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    # no software/version stamp: the same inputs give the same bytes
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def _axes_labels(ax, window: int) -> None:
    ax.set_xlabel("episode")
    ax.set_ylabel(f"episode return (moving average of {window})")
    ax.grid(alpha=0.3)


def draw_variant(
    v: dict[str, Any], title: str, path: Path, window: int, confidence: float, ylim: tuple[float, float]
) -> None:
    """One paper panel: each seed's smoothed curve, their mean and its confidence band."""
    fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=110)
    x = np.arange(v["episodes"])
    style = _style(v["algo"], v["shaping"])
    for i, (seed, curve) in enumerate(zip(v["seeds"], v["per_seed"])):
        ax.plot(x, curve, color=style["color"], lw=0.7, alpha=0.35, label="one seed" if i == 0 else None)
    ax.plot(x, v["mean"], color=style["color"], lw=2.0, label=f"mean of {_seeds(len(v['seeds']))}")
    if v["half"] is not None:
        ax.fill_between(
            x,
            v["mean"] - v["half"],
            v["mean"] + v["half"],
            color=style["color"],
            alpha=0.2,
            label=f"{int(100 * confidence)}% CI of the mean (t, over seeds)",
        )
    ax.set_ylim(*ylim)
    ax.set_title(title)
    _axes_labels(ax, window)
    ax.legend(loc="lower right", fontsize=8)
    _save(fig, path)


def draw_all(
    variants: dict[str, dict[str, Any]], path: Path, window: int, confidence: float, ylim: tuple[float, float]
) -> None:
    """Every variant's mean curve and band on one axes."""
    fig, ax = plt.subplots(figsize=(8.5, 5.0), dpi=110)
    for v in variants.values():
        x = np.arange(v["episodes"])
        style = _style(v["algo"], v["shaping"])
        ax.plot(
            x,
            v["mean"],
            lw=1.8,
            **style,
            label=f"{label(v['algo'], v['shaping'])} ({_seeds(len(v['seeds']))})",
        )
        if v["half"] is not None:
            ax.fill_between(x, v["mean"] - v["half"], v["mean"] + v["half"], color=style["color"], alpha=0.1)
    ax.set_ylim(*ylim)
    ax.set_title(f"All variants: mean over seeds, {int(100 * confidence)}% CI bands (2 seeds or more)")
    _axes_labels(ax, window)
    ax.legend(loc="lower right", fontsize=8)
    _save(fig, path)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def _num(x: float | None, digits: int = 6) -> float | None:
    return None if x is None else round(float(x), digits)


def write_report(cfg: DictConfig, summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """report.md, metrics.json and results/ into `out`; returns metrics.json's content."""
    r = cfg.report
    window, conf = int(r.window), float(r.confidence)
    variants, effects = summary["variants"], summary["effects"]
    res = out / "results"
    (res / "curves").mkdir(parents=True)
    figures: list[tuple[str, str]] = []

    # every curve figure shares one y range, that of the seeds' curves (a 2-seed t band can be far wider), so
    # the panels compare at a glance
    lo = min(float(v["per_seed"].min()) for v in variants.values())
    hi = max(float(v["per_seed"].max()) for v in variants.values())
    pad = 0.08 * (hi - lo or 1.0)
    ylim = (lo - pad, hi + pad)
    for algo, shaping, fig_no in PAPER_FIGURES:
        v = variants.get(f"{algo}-{shaping}")
        if v is None:
            continue
        title = f"{label(algo, shaping)} (paper Fig. {fig_no})"
        name = f"reward_{algo}_{'with_rs' if shaping == 'lyapunov' else 'wo_rs'}.png"
        draw_variant(v, title, res / name, window, conf, ylim)
        figures.append((title, name))
    draw_all(variants, res / "reward_all.png", window, conf, ylim)

    # the curve series, one CSV per variant (dvc.yaml declares the folder as plots)
    for name, v in variants.items():
        half = v["half"] if v["half"] is not None else np.full_like(v["mean"], np.nan)
        rows = [
            [e, _num(m), _num(m - h) if h == h else "", _num(m + h) if h == h else ""]
            for e, (m, h) in enumerate(zip(v["mean"], half))
        ]
        _write_csv(
            res / "curves" / f"{name}.csv", ["episode", "return_smoothed_mean", "ci_low", "ci_high"], rows
        )

    # Table 2 beside the paper's
    t2_rows, t2_csv = [], []
    for name, v in variants.items():
        t, paper = v["table2"], PAPER_TABLE2.get((v["algo"], v["shaping"]))
        p = [f"{x:.2f}" for x in paper] if paper else ["-", "-", "-"]
        t2_rows.append(
            [
                label(v["algo"], v["shaping"]),
                str(len(v["seeds"])),
                f"{t['min']:.2f}",
                f"{t['max']:.2f}",
                f"{t['avg']:.2f}",
                _fmt_ci(t["avg_ci"], lambda x: f"{x:.2f}"),
                *p,
            ]
        )
        t2_csv.append(
            [
                name,
                len(v["seeds"]),
                _num(t["min"]),
                _num(t["max"]),
                _num(t["avg"]),
                *(_num(x) for x in (t["avg_ci"] or (None, None))),
                *(paper or (None, None, None)),
            ]
        )
    _write_csv(
        res / "table2.csv",
        [
            "variant",
            "seeds",
            "min",
            "max",
            "avg",
            "avg_ci_low",
            "avg_ci_high",
            "paper_min",
            "paper_max",
            "paper_avg",
        ],
        t2_csv,
    )

    # the evaluation table, bootstrap intervals over seeds
    ev_rows, ev_csv = [], []
    for name, v in variants.items():
        row, crow = [label(v["algo"], v["shaping"]), str(len(v["seeds"]))], [name, len(v["seeds"])]
        for key, (measure, _) in MEASURES.items():
            m = v["eval"][key]
            fmt = VALUE_FORMATS[measure].format
            row.append(f"{fmt(m['mean'])} {_fmt_ci(m['ci'], fmt)}")
            crow += [_num(m["mean"]), *(_num(x) for x in (m["ci"] or (None, None)))]
        ev_rows.append(row)
        ev_csv.append(crow)
    ev_header = ["variant", "seeds"] + [
        f"{k.split('/')[1]}{s}" for k in MEASURES for s in ("", "_ci_low", "_ci_high")
    ]
    _write_csv(res / "evaluation.csv", ev_header, ev_csv)
    _write_csv(
        res / "shaping_effect.csv",
        ["algo", "shaping", "measure", "diff", "ci_low", "ci_high"],
        [
            [
                e["algo"],
                e["shaping"],
                e["measure"],
                _num(e["diff"]),
                *(_num(x) for x in (e["ci"] or (None, None))),
            ]
            for e in effects
        ],
    )

    # each variant's first-seed trajectories, beside the tables
    for name, v in variants.items():
        shutil.copyfile(v["cells"][0].eval_dir / "trajectories.png", res / f"trajectories_{name}.png")

    metrics = {
        name: {
            "seeds": len(v["seeds"]),
            **{f"train_return_{k}": _num(v["table2"][k]) for k in ("min", "max", "avg")},
            **{
                f"{key.split('/')[1]}{s}": _num(x)
                for key in MEASURES
                for s, x in zip(
                    ("", "_ci_low", "_ci_high"),
                    (v["eval"][key]["mean"], *(v["eval"][key]["ci"] or (None,) * 2)),
                )
            },
        }
        for name, v in variants.items()
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")

    episodes = sorted({v["episodes"] for v in variants.values()})
    seeds = sorted({s for v in variants.values() for s in v["seeds"]})
    eval_eps = sorted({v["eval_episodes"] for v in variants.values()})
    world = Path(cfg.build_world.figure)
    md = [
        f"# lyapnav report: experiment `{cfg.experiment_name}`",
        "",
        f"Variants {', '.join(f'`{n}`' for n in variants)} (algo-shaping), seeds {seeds}, "
        f"{'/'.join(map(str, episodes))} training episodes each; reward `{cfg.env.reward.name}`. "
        "Returns are the environment's own reward, before any shaping, so variants compare. "
        f"Evaluation: {'/'.join(map(str, eval_eps))} single-goal episodes per run, deterministic policy, "
        "pybullet engine, episode seeds never used in training.",
        "",
    ]
    if world.is_file():
        shutil.copyfile(world, res / "world.png")
        md += ["## World", "", "![world](results/world.png)", ""]
    md += [
        "## Reward curves (the paper's Figs. 4-5)",
        "",
        f"Episode return, smoothed by a trailing moving average of {window} episodes per seed, then averaged "
        "over "
        f"seeds; the band is the {int(100 * conf)}% t-interval of that mean over seeds (none with one seed).",
        "",
    ]
    md += [f"![{t}](results/{n})" for t, n in figures] + [
        "",
        "## All variants",
        "",
        "![all variants](results/reward_all.png)",
        "",
    ]
    md += [
        "## Table 2: min / max / avg reward",
        "",
        f"How computed: each seed's episode returns are smoothed by the trailing moving average of {window} "
        "episodes; the curves are averaged over seeds; min, max and avg are the minimum, maximum and mean of "
        f"that averaged curve over all episodes. The avg interval is a {int(100 * conf)}% percentile "
        "bootstrap over seeds of each seed's own average. The paper's numbers are ROBOTIS's reward in "
        f"Gazebo, a different scale from `{cfg.env.reward.name}` here: compare the ordering of the variants, "
        "not the values.",
        "",
        _md_table(
            ["variant", "seeds", "min", "max", "avg", "avg 95% CI", "paper min", "paper max", "paper avg"],
            t2_rows,
        ),
        "",
    ]
    md += [
        "## Evaluation",
        "",
        f"Mean over seeds with its {int(100 * conf)}% percentile bootstrap interval over seeds "
        f"({int(r.bootstrap.resamples)} resamples). SPL: success weighted by (straight-line distance to the "
        "goal "
        "circle) / max(path length, that distance).",
        "",
        _md_table(["variant", "seeds", *[m for m, _ in MEASURES.values()]], ev_rows),
        "",
        "### Did shaping help?",
        "",
        overall_sentence(effects),
        "",
    ]
    md += [f"- {effect_sentence(e, conf)}" for e in effects] + [""]
    md += ["## Trajectories (first seed of each variant)", ""]
    md += [f"![{n}](results/trajectories_{n}.png)" for n in variants] + [""]
    (out / "report.md").write_text("\n".join(md))
    return metrics


def log_to_mlflow(cfg: DictConfig, out: Path, metrics: dict[str, Any]) -> str:
    """An MLflow run "report" holding the report's files as artifacts and its numbers as metrics."""
    tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
    tracker.start(
        "report",
        {"stage": "report", "experiment": str(cfg.experiment_name), "git_commit": git_commit()},
        {f"report.{k}": v for k, v in sorted(flatten(to_dict(cfg.report)).items())},
    )
    try:
        tracker.metrics(
            {
                f"report/{name}/{k}": v
                for name, m in metrics.items()
                for k, v in m.items()
                if isinstance(v, (int, float))
            },
            step=0,
        )
        tracker.artifacts([out / "report.md", out / "metrics.json"])
        tracker.client.log_artifacts(tracker.run_id, str(out / "results"), artifact_path="results")
    except BaseException:
        tracker.finish("FAILED")
        raise
    tracker.finish("FINISHED")
    return tracker.run_id




def run(cfg: DictConfig) -> dict[str, Any]:
    """Aggregate report.matrix's runs of this experiment into report.out_dir and an MLflow run."""
    runs = cells(cfg)
    validate(cfg, runs)
    summary = summarise(cfg, runs)
    out = Path(cfg.report.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # write everything beside the target, then swap it in: an error leaves the previous report whole
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        staged = Path(tmp)
        metrics = write_report(cfg, summary, staged)
        if (out / "results").exists():
            shutil.rmtree(out / "results")
        shutil.move(str(staged / "results"), out / "results")
        for f in ("metrics.json", "report.md"):
            os.replace(staged / f, out / f)
    run_id = log_to_mlflow(cfg, out, metrics)
    return {
        "report": str(out / "report.md"),
        "variants": sorted(summary["variants"]),
        "mlflow_run_id": run_id,
    }


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage(run, cfg)


if __name__ == "__main__":
    main()
