"""Outcome counts: evaluate tallies them from the env's episode path, eval.json keeps them, the report's rates and
TOST come from them exactly (a margin tie that float32 rates miss)."""

from __future__ import annotations

import json
import math

import pytest
import torch

import envs
from envs.config import ConfigError
from pipeline import outcomes
from pipeline.evaluate import metrics, rollout
from pipeline.report.hypotheses import tost_p
from pipeline.report.inputs import read_eval


def episodes(successes: int, n: int = 200) -> dict[str, torch.Tensor]:
    """rollout's per-episode tensors for n episodes of which the first `successes` reach the goal, the rest
    collide (20 steps each, 1.05 m from the goal circle, walked in 1.5 m; both exact in float32)."""
    won = torch.arange(n) < successes
    return {"success": won.float(), "collision": (~won).float(), "timeout": torch.zeros(n),
            "steps": torch.full((n,), 20.0), "path": torch.full((n,), 1.5), "return": torch.full((n,), 10.0),
            "d_start": torch.full((n,), 1.25)}


def eval_entry(successes: int, n: int = 200) -> dict:
    """What evaluate writes into eval.json for one start mode (its metrics without the eval/ prefix)."""
    return {"episode_seed": 200000, "random_start": True, "world": "turtlebot3_stage2", "pybullet_collision": None,
            **{k.removeprefix("eval/"): v for k, v in metrics(episodes(successes, n), 0.2, 0.2).items()}}


def eval_doc(entry: dict) -> str:
    """eval.json as evaluate writes it, with `entry` as its one start mode."""
    return json.dumps({"run_dir": "artifacts/runs/x/ppo-none/s0", "algo": "ppo", "shaping": "none", "seed": 0,
                       "backend": "batched", "engine": "env", "world": "turtlebot3_stage2",
                       "starts": {"random": entry}})


def report_rates(tmp_path, ks: list[int]) -> list[float]:
    """Each k's evaluation written as eval.json and read back the report's way: its success rate per seed."""
    out = []
    for i, k in enumerate(ks):
        folder = tmp_path / f"s{i}"
        folder.mkdir(parents=True)
        (folder / "eval.json").write_text(eval_doc(eval_entry(k)))
        out.append(read_eval(folder)["starts"]["random"]["success_rate"])
    return out


def test_metrics_store_counts_and_their_exact_rates():
    m = metrics(episodes(191), 0.2, 0.2)
    assert (m["eval/successes"], m["eval/collisions"], m["eval/timeouts"], m["eval/episodes"]) == (191, 9, 0, 200)
    assert all(type(m[f"eval/{k}"]) is int for k in outcomes.COUNTS)
    # 191 / 200 in float64, not float32's 0.9549999833106995
    assert m["eval/success_rate"] == 0.955 and m["eval/collision_rate"] == 0.045 and m["eval/timeout_rate"] == 0.0
    # SPL = 0.955 * (1.25 - 0.2) / 1.5, in float64; time to goal 20 steps x 0.2 s
    assert m["eval/spl"] == pytest.approx(0.955 * 1.05 / 1.5, abs=1e-12) and m["eval/time_to_goal_s"] == 4.0


def test_tost_at_the_exact_margin_tie_is_hand_computed(tmp_path):
    """Shaped seeds 191 191 194 194 of 200 (0.955 0.955 0.97 0.97), baseline 191 191 194 197 (... 0.985), margin 3 pp.

    Lower test, shaped + 0.03 = 0.985 0.985 1.0 1.0 against 0.955 0.955 0.97 0.985: the shaped 0.985s tie the
    baseline's, mid-ranks 1.5 1.5 3 5 5 5 7.5 7.5, the shaped rank sum 5 + 5 + 7.5 + 7.5 = 25, the largest any 4
    of the 8 reach: both 7.5s and two of the three 5s, C(3, 2) = 3 of C(8, 4) = 70 subsets, p = 3/70. Upper test,
    shaped - 0.03 all below the baseline: the one smallest subset, 1/70. TOST p = max = 3/70 = 0.043 < 0.05.
    With float32 rates 0.955 + 0.03 = 0.98499998 falls below 0.98500001: shaped ranks 4.5 4.5 7.5 7.5, sum 24,
    reached by 4 subsets (25.5 twice, 24 twice), p = 4/70 = 0.057 > 0.05: the equivalence would be missed."""
    x, y = report_rates(tmp_path / "x", [191, 191, 194, 194]), report_rates(tmp_path / "y", [191, 191, 194, 197])
    assert x == [0.955, 0.955, 0.97, 0.97] and y == [0.955, 0.955, 0.97, 0.985]
    assert tost_p(x, y, 0.03) == pytest.approx(3 / 70, abs=1e-12)
    as_float32 = [float(torch.tensor(v, dtype=torch.float32)) for v in (*x, *y)]
    assert tost_p(as_float32[:4], as_float32[4:], 0.03) == pytest.approx(4 / 70, abs=1e-12)


class _Idle(torch.nn.Module):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], 2)


class _Straight(torch.nn.Module):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.ones(obs.shape[0], 2) * torch.tensor([1.0, 0.0])


def test_rollout_outcomes_come_from_the_episode_path():
    """Standing still: every episode a time-out at exactly max_episode_steps; full speed ahead from the origin in
    stage 1 (no obstacles): into the wall 1.85 m ahead, a collision, or a goal on the way."""
    cfg = envs.load_env_cfg()
    cfg.max_episode_steps = 5
    r, _ = rollout(torch.jit.script(_Idle()), cfg, 6, seed=100000, backend="batched")
    m = metrics(r, 0.2, 0.2)
    assert (m["eval/successes"], m["eval/collisions"], m["eval/timeouts"]) == (0, 0, 6) and m["eval/timeout_rate"] == 1.0
    assert r["steps"].tolist() == [5.0] * 6 and math.isnan(m["eval/time_to_goal_s"])
    stage1 = envs.load_env_cfg("turtlebot3_stage1")
    r, _ = rollout(torch.jit.script(_Straight()), stage1, 6, seed=100000, backend="batched")
    m = metrics(r, 0.2, 0.2)
    assert m["eval/timeouts"] == 0 and m["eval/collisions"] >= 1 and m["eval/successes"] + m["eval/collisions"] == 6
    # each episode ended once, in one outcome, and before the step limit
    assert ((r["success"] + r["collision"] + r["timeout"]) == 1).all() and bool((r["steps"] < 500).all())


@pytest.mark.parametrize("change, says", [
    # one field off its declaration (envs/files.yaml) is the schema's sentence, before any count is read
    ({"successes": None}, "lacks the field starts.random.successes (an integer in [0, inf))"),
    ({"episodes": 200.0}, "has starts.random.episodes = 200.0, which must be an integer in [1, inf)"),
    ({"successes": 201, "collisions": -1}, "has starts.random.collisions = -1, which must be an integer in [0, inf)"),
    # counts each within its declaration that disagree with one another are pipeline.outcomes'
    ({"successes": 201}, "start mode 'random', has counts"),
    ({"timeouts": 3}, "the three must sum to episodes"),
    ({"success_rate": 0.95499998}, "not its counts' k / episodes"),
])
def test_bad_counts_are_one_sentence(tmp_path, change, says):
    entry = {k: v for k, v in {**eval_entry(191), **change}.items() if v is not None}
    (tmp_path / "eval.json").write_text(eval_doc(entry))
    with pytest.raises(ConfigError) as err:
        read_eval(tmp_path)
    text = str(err.value)
    assert text.startswith(f"evaluate.out_dir = {str(tmp_path)!r} is invalid: ") and says in text
    assert "\n" not in text and text.endswith(".")
