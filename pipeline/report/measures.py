"""What the report measures and how it names things: one MEASURES table that every table, figure,
verdict and metrics.json entry reads. Adding a measure is one `Measure(...)` entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING
import zlib

import numpy as np

if TYPE_CHECKING:
    from pipeline.report.inputs import SeedRun


@dataclass(frozen=True)
class Measure:
    """One per-seed number the report aggregates over seeds and compares between shapings."""

    key: str
    """Its key in metrics.json and the CSV tables, e.g. "success_rate"."""
    label: str
    """Its name in tables and figures, e.g. "success rate"."""
    higher_is_better: bool
    """Direction: for a lower-is-better measure P(improvement) is P(shaped < unshaped)."""
    value: Callable[[float], str]
    """How one value is written, e.g. 0.987 -> "98.7%"."""
    diff: Callable[[float], str]
    """How a difference (shaped - unshaped) is written, e.g. 0.1 -> "+10.0 pp"."""
    per_seed: Callable[[SeedRun, str], float]
    """A seed's value, from that seed's run and the group: an evaluation start mode, or "train"."""
    group: str
    """"eval": one instance per evaluation start mode (eval.json "starts"); "train": from episodes.csv."""
    tau: tuple[float, float] | None = None
    """Threshold range of its performance profile; None: the range of the data."""


def _rate(x: float) -> str:
    return f"{x:.1%}"


def _pp(x: float) -> str:
    return f"{100 * x:+.1f} pp"


def _eval(key: str) -> Callable[[SeedRun, str], float]:
    return lambda run, start: float(run.eval["starts"][start][key])


def _return_auc(run: SeedRun, _group: str) -> float:
    # AUC of the learning curve, normalised by the task's reward (see inputs.RewardScale):
    #   AUC = (1/E) * sum_{e<E} (R_e - r_collision) / (r_goal - r_collision)
    return float(np.mean(run.reward.normalise(run.returns[: run.span])))


MEASURES: tuple[Measure, ...] = (
    Measure("success_rate", "success rate", True, _rate, _pp, _eval("success_rate"), "eval", (0.0, 1.0)),
    Measure("collision_rate", "collision rate", False, _rate, _pp, _eval("collision_rate"), "eval",
            (0.0, 1.0)),
    Measure("spl", "SPL", True, "{:.3f}".format, "{:+.3f}".format, _eval("spl"), "eval", (0.0, 1.0)),
    Measure("return_auc", "normalised training return (AUC)", True, "{:.3f}".format, "{:+.3f}".format,
            _return_auc, "train"),
)

def measure(key: str) -> Measure:
    """The MEASURES entry with this key (a config names measures by key: report.verdict.primary.measure)."""
    return next(m for m in MEASURES if m.key == key)


def margin_text(m: Measure, delta: float) -> str:
    """An equivalence margin as the report writes it: 0.03 -> "3.0 pp" for a rate (the ± is the caller's)."""
    return m.diff(delta).lstrip("+")


# the shaping every other shaping is compared with
BASELINE = "none"
# display names; any other value is shown as itself (an algorithm's name in capitals: ppo -> PPO, td3 -> TD3)
SHAPING_LABELS = {
    "none": "w/o RS",
    "lyapunov": "with RS",
    "lyapunov_value": "with RS on values",
    "potential": "potential-based RS",
}
GROUP_LABELS = {
    "origin": "from the ROBOTIS origin",
    "random": "from random free start poses",
    "train": "during training",
}
# the colours of the paper's two algorithms in our figures so far; any other algorithm gets one from its name
ALGO_COLOURS = {"ppo": "tab:blue", "ddpg": "tab:orange"}
PALETTE = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
SHAPING_STYLES = {"none": "--", "lyapunov": "-", "lyapunov_value": ":", "potential": "-."}

# the paper's Table 2 (min / max / avg reward), keyed by (algo, shaping)
PAPER_TABLE2 = {
    ("ddpg", "none"): (-1790.45, -360.87, -710.56),
    ("ppo", "none"): (-1407.45, -298.78, -679.43),
    ("ddpg", "lyapunov"): (-1290.22, -177.65, -477.06),
    ("ppo", "lyapunov"): (-1478.23, -155.06, -323.59),
}
# the paper's reward-curve panels, in its LaTeX source order: Fig. 4 (w/o RS) and Fig. 5 (with RS)
PAPER_FIGURES = (
    ("ddpg", "none", "4a"),
    ("ppo", "none", "4b"),
    ("ddpg", "lyapunov", "5a"),
    ("ppo", "lyapunov", "5b"),
)


def algo_label(algo: str) -> str:
    return algo.upper()


def label(algo: str, shaping: str) -> str:
    """The paper's name of a variant, e.g. "PPO with RS"."""
    return f"{algo_label(algo)} {SHAPING_LABELS.get(shaping, shaping)}"


def split_group(group: str) -> tuple[str, str | None]:
    """An evaluation group's start mode and world: "origin" -> ("origin", None) (the train world),
    "random.turtlebot3_stage3" -> ("random", "turtlebot3_stage3") (evaluate.worlds)."""
    start, _, world = group.partition(".")
    return start, world or None


def group_label(group: str) -> str:
    start, world = split_group(group)
    return GROUP_LABELS.get(start, start) + (f" in {world}" if world else "")


def colour(algo: str) -> str:
    """A colour per algorithm, the same in every figure and every run (a hash of its name, not of its order)."""
    return ALGO_COLOURS.get(algo) or PALETTE[zlib.crc32(algo.encode()) % len(PALETTE)]
