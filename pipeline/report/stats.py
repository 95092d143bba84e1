"""Statistics over seeds, thin over rliable (Agarwal et al., NeurIPS 2021).

Scores are (seeds x 1 task) matrices. Every bootstrap is rliable's stratified (over seeds) percentile
bootstrap, seeded per quantity from (report.rliable.seed, its names): the same inputs give the same
intervals, and one interval does not move when another variant joins the matrix.
"""

from __future__ import annotations

import contextlib
import math
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from absl import logging as absl_logging
from rliable import library as rly
from rliable import metrics as rlm
from scipy import stats as sps

@dataclass(frozen=True)
class Aggregate:
    """IQM and mean over seeds, each with its bootstrap CI (None with one seed)."""

    iqm: float
    iqm_ci: tuple[float, float] | None
    mean: float
    mean_ci: tuple[float, float] | None


@dataclass(frozen=True)
class Improvement:
    """P(X better than Y) over seed pairs, with its bootstrap CI (None below 2 seeds on a side)."""

    p: float
    ci: tuple[float, float] | None


@contextlib.contextmanager
def seeded(seed: int, *names: str) -> Iterator[None]:
    """numpy's global generator seeded from (seed, names) inside the block, restored after it, and rliable's
    progress logging quiet.

    rliable's StratifiedBootstrap draws its indices from np.random, not from its random_state.
    """
    state, verbosity = np.random.get_state(), absl_logging.get_verbosity()
    np.random.seed([seed, *(zlib.crc32(n.encode()) for n in names)])
    # rliable logs "Calculating estimates for x ..." at INFO for every quantity: 74 lines in a dvc repro log
    absl_logging.set_verbosity(absl_logging.WARNING)
    try:
        yield
    finally:
        np.random.set_state(state)
        absl_logging.set_verbosity(verbosity)


def _column(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(-1, 1)


def _ci(bounds: np.ndarray, i: int) -> tuple[float, float]:
    return float(bounds[0, i]), float(bounds[1, i])


def aggregate(values: np.ndarray, reps: int, confidence: float, seed: int, *names: str) -> Aggregate:
    """IQM (25% trimmed mean) and mean of per-seed values, with stratified bootstrap CIs."""
    scores = _column(values)

    def both(s: np.ndarray) -> np.ndarray:
        return np.array([rlm.aggregate_iqm(s), rlm.aggregate_mean(s)])

    if len(scores) < 2:
        point = both(scores)
        return Aggregate(float(point[0]), None, float(point[1]), None)
    with seeded(seed, *names):
        point, bounds = rly.get_interval_estimates(
            {"x": scores}, both, reps=reps, confidence_interval_size=confidence
        )
    return Aggregate(float(point["x"][0]), _ci(bounds["x"], 0), float(point["x"][1]), _ci(bounds["x"], 1))


def improvement(
    x: np.ndarray, y: np.ndarray, higher_is_better: bool, reps: int, confidence: float, seed: int, *names: str
) -> Improvement:
    """P(X better than Y): rliable's probability of improvement, the Mann-Whitney U / (n_x n_y),
    i.e. P(X > Y) + P(X = Y)/2 over all seed pairs; for a lower-is-better measure, of -X over -Y.
    Seeds of X and Y are resampled independently (stratified independent bootstrap)."""
    sign = 1.0 if higher_is_better else -1.0
    sx, sy = sign * _column(x), sign * _column(y)

    def poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([rlm.probability_of_improvement(a, b)])

    if len(sx) < 2 or len(sy) < 2:
        return Improvement(float(poi(sx, sy)[0]), None)
    with seeded(seed, *names):
        point, bounds = rly.get_interval_estimates(
            {"xy": [sx, sy]}, poi, reps=reps, confidence_interval_size=confidence
        )
    return Improvement(float(point["xy"][0]), _ci(bounds["xy"], 0))


def profile(
    score_dict: dict[str, np.ndarray], taus: np.ndarray, higher_is_better: bool, reps: int, confidence: float,
    seed: int, *names: str,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable performance profiles: the fraction of seeds scoring above tau (below, lower-is-better)."""
    better = np.greater if higher_is_better else np.less

    def fraction(scores: np.ndarray, tau_list: np.ndarray) -> np.ndarray:
        return better(scores.reshape(-1, 1), np.asarray(tau_list)[None, :]).mean(axis=0)

    with seeded(seed, *names):
        return rly.create_performance_profile(
            {k: _column(v) for k, v in score_dict.items()}, taus, custom_profile_func=fraction, reps=reps,
            confidence_interval_size=confidence,
        )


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
    return mean, sps.t.ppf((1 + confidence) / 2, n - 1) * curves.std(axis=0, ddof=1) / math.sqrt(n)


def clopper_pearson(k: int, n: int, confidence: float) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial proportion k / n at `confidence`: the proportions whose
    one-sided binomial tests at (1 - confidence) / 2 keep k, i.e. Beta((1 - c) / 2; k, n - k + 1) and
    Beta((1 + c) / 2; k + 1, n - k), closed at 0 for k = 0 and at 1 for k = n."""
    tail = (1 - confidence) / 2
    low = 0.0 if k == 0 else float(sps.beta.ppf(tail, k, n - k + 1))
    high = 1.0 if k == n else float(sps.beta.ppf(1 - tail, k + 1, n - k))
    return low, high
