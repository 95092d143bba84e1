"""The report's figures: the paper's reward panels, and rliable's aggregate, profile and
P(improvement) plots. Every figure takes whatever variants and measures the summary holds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rliable import plot_utils  # noqa: E402

from pipeline.report import stats  # noqa: E402
from pipeline.report.measures import SHAPING_STYLES, colour, group_label, label  # noqa: E402
from pipeline.report.summary import Comparison, Scores, Summary, Variant  # noqa: E402

PROFILE_TAUS = 51  # thresholds per performance profile


def save(fig, path: Path) -> None:
    fig.tight_layout()
    # no software/version stamp: the same inputs give the same bytes
    fig.savefig(path, metadata={"Software": None}, bbox_inches="tight")
    plt.close(fig)


def _seeds(n: int) -> str:
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _style(v: Variant) -> dict[str, Any]:
    return {"color": colour(v.algo), "ls": SHAPING_STYLES.get(v.shaping, "-")}


def curve_ylim(variants: dict[str, Variant]) -> tuple[float, float]:
    """One y range for every curve figure, that of the seeds' curves (a 2-seed t band can be far wider)."""
    lo = min(float(v.curves.min()) for v in variants.values())
    hi = max(float(v.curves.max()) for v in variants.values())
    pad = 0.08 * (hi - lo or 1.0)
    return lo - pad, hi + pad


def _curve_axes(ax, window: int, ylim: tuple[float, float]) -> None:
    ax.set_ylim(*ylim)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"episode return (moving average of {window})")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)


def reward_panel(v: Variant, title: str, path: Path, window: int, confidence: float,
                 ylim: tuple[float, float]) -> None:
    """One paper panel: each seed's smoothed curve, their mean and its confidence band."""
    fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=110)
    x = np.arange(v.curves.shape[1])
    style = _style(v)
    for i, curve in enumerate(v.curves):
        ax.plot(x, curve, color=style["color"], lw=0.7, alpha=0.35, label="one seed" if i == 0 else None)
    ax.plot(x, v.mean, color=style["color"], lw=2.0, label=f"mean of {_seeds(len(v.runs))}")
    if v.half is not None:
        ax.fill_between(x, v.mean - v.half, v.mean + v.half, color=style["color"], alpha=0.2,
                        label=f"{int(100 * confidence)}% CI of the mean (t, over seeds)")
    ax.set_title(title)
    _curve_axes(ax, window, ylim)
    save(fig, path)


def reward_all(variants: dict[str, Variant], path: Path, window: int, confidence: float,
               ylim: tuple[float, float]) -> None:
    """Every variant's mean curve and band on one axes."""
    fig, ax = plt.subplots(figsize=(8.5, 5.0), dpi=110)
    for v in variants.values():
        x = np.arange(v.curves.shape[1])
        style = _style(v)
        ax.plot(x, v.mean, lw=1.8, **style, label=f"{label(v.algo, v.shaping)} ({_seeds(len(v.runs))})")
        if v.half is not None:
            ax.fill_between(x, v.mean - v.half, v.mean + v.half, color=style["color"], alpha=0.1)
    ax.set_title(f"All variants: mean over seeds, {int(100 * confidence)}% CI bands (2 seeds or more)")
    _curve_axes(ax, window, ylim)
    save(fig, path)


# where a line style cannot tell shapings apart (aggregates' bars): the algorithm's hue, mixed with white
# for the unshaped baseline and with black for a second or third shaping
SHAPING_SHADES = {"none": 0.5, "lyapunov": 0.0, "lyapunov_value": -0.35, "potential": -0.55}


def _shade(v: Variant) -> tuple[float, float, float]:
    """v.algo's hue, lighter (mixed with white) or darker (with black) by SHAPING_SHADES[v.shaping]."""
    rgb = np.array(mcolors.to_rgb(colour(v.algo)))
    amount = SHAPING_SHADES.get(v.shaping, 0.0)
    mix = np.ones(3) if amount > 0 else np.zeros(3)
    return tuple(float(c) for c in (1 - abs(amount)) * rgb + abs(amount) * mix)


def _palette(summary: Summary) -> dict[str, Any]:
    """Each variant's colour by its label: one hue per algorithm (measures.colour), a shade per shaping."""
    return {label(v.algo, v.shaping): _shade(v) for v in summary.variants.values()}


def _ci(agg: stats.Aggregate) -> tuple[float, float]:
    return agg.iqm_ci or (agg.iqm, agg.iqm)


def aggregates(summary: Summary, group: str, path: Path, confidence: float) -> None:
    """rliable's interval plot of each variant's IQM and its CI, per measure, with every seed as a dot."""
    rows = [s for s in summary.scores if s.group == group]
    names = {n: label(v.algo, v.shaping) for n, v in summary.variants.items()}
    points = {names[n]: np.array([s.aggregates[n].iqm for s in rows]) for n in names}
    intervals = {names[n]: np.array([_ci(s.aggregates[n]) for s in rows]).T for n in names}
    fig, axes = plot_utils.plot_interval_estimates(
        points, intervals, [s.measure.label for s in rows], algorithms=list(names.values()),
        colors=_palette(summary), row_height=0.75, subfigure_width=4.0,
        xlabel=f"IQM over seeds (bar: {int(100 * confidence)}% CI; dots: seeds)",
    )
    for ax, s in zip(np.atleast_1d(axes), rows):
        for i, n in enumerate(names):
            x = s.values[n]
            # seeds spread vertically within the bar, in seed order
            y = i + np.linspace(-0.22, 0.22, len(x)) if len(x) > 1 else np.full(1, float(i))
            ax.scatter(x, y, s=12, color="k", alpha=0.6, zorder=3, lw=0)
    fig.suptitle(f"Aggregates {group_label(group)}", y=1.08)
    save(fig, path)


def _taus(s: Scores) -> np.ndarray:
    if s.measure.tau is not None:
        lo, hi = s.measure.tau
    else:
        allv = np.concatenate(list(s.values.values()))
        lo, hi = float(allv.min()), float(allv.max())
        lo, hi = (lo - 0.5, hi + 0.5) if lo == hi else (lo, hi)
    return np.linspace(lo, hi, PROFILE_TAUS)


def profiles(summary: Summary, group: str, path: Path, reps: int, confidence: float, seed: int) -> None:
    """rliable performance profiles per measure: the fraction of seeds doing better than tau."""
    rows = [s for s in summary.scores if s.group == group]
    names = {n: label(v.algo, v.shaping) for n, v in summary.variants.items()}
    # a pair reads as a pair: one hue per algorithm, one line style per shaping (as in reward_all)
    colours = {names[n]: _style(v)["color"] for n, v in summary.variants.items()}
    styles = {names[n]: _style(v)["ls"] for n, v in summary.variants.items()}
    fig, axes = plt.subplots(1, len(rows), figsize=(4.6 * len(rows), 3.8), dpi=110, squeeze=False)
    for ax, s in zip(axes[0], rows):
        taus = _taus(s)
        values = {names[n]: x for n, x in s.values.items()}
        prof, cis = stats.profile(values, taus, s.measure.higher_is_better, reps, confidence, seed, group,
                                  s.measure.key, "profile")
        op = ">" if s.measure.higher_is_better else "<"
        plot_utils.plot_performance_profiles(
            prof, taus, performance_profile_cis=cis, ax=ax, colors=colours, linestyles=styles,
            xlabel=rf"{s.measure.label} ($\tau$)", ylabel=rf"fraction of seeds with score {op} $\tau$",
            labelsize="medium", ticklabelsize="small",
        )
        ax.set_title(s.measure.label)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Performance profiles {group_label(group)} ({int(100 * confidence)}% CI bands)")
    save(fig, path)


def improvement(comparisons: list[Comparison], path: Path, confidence: float) -> None:
    """rliable's P(improvement) plot: P(shaped better than unshaped) and its CI, per algorithm and measure."""
    groups = list(dict.fromkeys(c.group for c in comparisons))
    fig, axes = plt.subplots(len(groups), 1, figsize=(7.5, 0.55 * len(comparisons) + 1.2 * len(groups)),
                             dpi=110, squeeze=False)
    for ax, group in zip(axes[:, 0], groups):
        rows = [c for c in comparisons if c.group == group]
        # rliable splits each key at the separator into the left and the right label
        est = {f"{label(c.question.subject, c.question.treatment)}: {c.measure.label}|"
               f"{label(c.question.subject, c.question.control)}": c.improvement.p for c in rows}
        cis = {k: c.improvement.ci or (c.improvement.p, c.improvement.p) for k, c in zip(est, rows)}
        plot_utils.plot_probability_of_improvement(
            est, cis, pair_separator="|", ax=ax, xticks=[0.0, 0.25, 0.5, 0.75, 1.0],
            xlabel=f"P(shaped better than unshaped), {100 * confidence:.4g}% CI", left_ylabel="",
            right_ylabel="", labelsize="medium", ticklabelsize="small",
        )
        ax.axvline(0.5, color="k", lw=0.8, ls=":")
        ax.set_xlim(-0.02, 1.02)
        ax.set_title(group_label(group))
    save(fig, path)
