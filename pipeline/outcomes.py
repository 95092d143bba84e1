"""How evaluation episodes ended, as counts: what eval.json holds per start mode, declared once for its writer
(pipeline.evaluate) and its reader (pipeline.report).

A single-goal episode ends in exactly one outcome: at its goal, in a collision, or at the timeout. eval.json keeps
each outcome's count k and the number of episodes n as integers, and each rate as k / n computed in Python (float64).
The report computes its rates from the counts again, so no rate is ever a float32 mean: 191 of 200 successes is
0.955, which shifted by a 3 pp margin ties 0.985 exactly, where float32's 0.95499998 falls below it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from envs.config import is_int, require

# outcome -> (its count's key, its rate's key) in an eval.json start mode
OUTCOMES: dict[str, tuple[str, str]] = {
    "success": ("successes", "success_rate"),
    "collision": ("collisions", "collision_rate"),
    "timeout": ("timeouts", "timeout_rate"),
}
EPISODES = "episodes"
COUNTS = (*(count for count, _ in OUTCOMES.values()), EPISODES)


def rates(counts: dict[str, int]) -> dict[str, float]:
    """Each outcome's rate k / n from the counts (Python's int / int: the float64 nearest to the fraction)."""
    n = counts[EPISODES]
    return {rate: counts[count] / n for count, rate in OUTCOMES.values()}


def exact_rates(entry: dict[str, Any], eval_dir: Path, group: str) -> dict[str, float]:
    """The rates of one eval.json start mode, from its counts, after checking them: integers, n >= 1, each outcome
    in [0, n], summing to n. An eval.json without counts (written before lyapnav stored them, with float32 rates) is
    refused: its rates cannot be told from their rounding."""
    where = f"{eval_dir / 'eval.json'}, start mode {group!r},"
    got = {k: entry.get(k) for k in COUNTS}
    require(all(is_int(v) for v in got.values()), "evaluate.out_dir", str(eval_dir),
            f"{where} must hold integer episode counts {', '.join(COUNTS)} (got {got}); an evaluation from before "
            "lyapnav stored counts: rerun it (dvc repro)")
    n = got[EPISODES]
    require(n >= 1 and all(0 <= got[c] <= n for c in COUNTS) and sum(got[c] for c, _ in OUTCOMES.values()) == n,
            "evaluate.out_dir", str(eval_dir),
            f"{where} has counts {got}: each outcome must lie in [0, episodes] and the three must sum to episodes "
            f"(every episode ends in one); rerun the evaluation")
    exact = rates(got)
    stored = {k: entry.get(k) for k in exact}
    require(stored == exact, "evaluate.out_dir", str(eval_dir),
            f"{where} has rates {stored}, not its counts' k / episodes {exact}; rerun the evaluation")
    return exact
