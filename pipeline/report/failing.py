"""Seeds that fail: per arm, the share of seeds whose primary measure falls below a declared threshold
(report.failing.below) with its exact binomial (Clopper-Pearson) interval, and a nonparametric tolerance interval,
the range that holds `content` of all seeds with `confidence` (order statistics; Patterson et al., JMLR 2024,
"Empirical design in reinforcement learning"). A failure that is a whole seed, not a few episodes, shows here
and not in a mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig
from scipy import stats as sps

from envs.config import is_real, require

from pipeline.report.stats import clopper_pearson


def validate(cfg: DictConfig) -> None:
    """report.failing: the threshold and the tolerance interval's content and confidence."""
    f = cfg.report.failing
    require(is_real(f.below), "report.failing.below", f.below, "must be a number (the primary measure's value "
            "below which a seed fails, e.g. 0.8 for the success rate)")
    for key in ("content", "confidence"):
        require(is_real(f[key]) and 0 < f[key] < 1, f"report.failing.{key}", f[key], "must be in (0, 1)")


def coverage_confidence(n: int, r: int, content: float) -> float:
    """The confidence that [X_(r), X_(n + 1 - r)] of n seeds holds at least `content` of the distribution: its
    coverage is Beta(n + 1 - 2r, 2r) distributed for any continuous distribution, so the confidence is
    P(Beta >= content)."""
    return float(sps.beta.sf(content, n + 1 - 2 * r, 2 * r))


def seeds_for(content: float, confidence: float) -> int:
    """The fewest seeds whose range [min, max] is a `content` / `confidence` tolerance interval (46 for 90% / 95%)."""
    n = 2
    while coverage_confidence(n, 1, content) < confidence:
        n += 1
    return n


@dataclass(frozen=True)
class Failing:
    """One arm's failing seeds and the range its seeds lie in."""

    failed: int
    seeds: int
    ci: tuple[float, float]
    """Clopper-Pearson interval of the failing share at report.confidence."""
    tolerance: tuple[float, float]
    """The narrowest symmetric order-statistic interval [X_(r), X_(n+1-r)] reaching `confidence`; [min, max] where
    none does (then `reached` is False and `achieved` is what [min, max] gives)."""
    achieved: float
    """The confidence the tolerance interval holds `content` of the seeds with."""
    reached: bool


def failing(x: np.ndarray, below: float, higher_is_better: bool, content: float, confidence: float,
            level: float) -> Failing:
    """Failing seeds (below the threshold; above it for a lower-is-better measure) and the tolerance interval."""
    x = np.sort(np.asarray(x, float))
    n = len(x)
    k = int(np.sum(x < below)) if higher_is_better else int(np.sum(x > below))
    # the largest r (narrowest interval) whose coverage still reaches the confidence
    r = max((r for r in range(1, (n + 1) // 2 + 1) if 2 * r <= n and coverage_confidence(n, r, content) >= confidence),
            default=0)
    reached = r > 0
    r = max(r, 1)
    achieved = coverage_confidence(n, r, content) if n >= 2 else 0.0
    return Failing(k, n, clopper_pearson(k, n, level), (float(x[r - 1]), float(x[n - r])), achieved, reached)
