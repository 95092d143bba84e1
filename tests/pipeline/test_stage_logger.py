"""The one logging path of both runners (pipeline.runners.stage_logger): hand-computed averages, rsl_rl's seam."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.utils.log_writer import LogWriter

from pipeline.runners.stage_logger import StageLogger


class ListWriter(LogWriter):
    """A real LogWriter that keeps what it is given (named by class_name, as cfg["logger"] names one)."""

    def __init__(self, log_dir: str | None = None, label: str = "") -> None:
        self.log_dir, self.label, self.rows, self.flushes, self.stopped = log_dir, label, [], 0, False

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        self.rows.append((tag, float(scalar_value), int(global_step)))

    def flush(self) -> None:
        self.flushes += 1

    def stop(self) -> None:
        self.stopped = True


def step(logger: StageLogger, **terms: list[float]) -> None:
    extras = {"log": {k: torch.tensor(v) for k, v in terms.items()}}
    logger.process_env_step(torch.zeros(2), torch.zeros(2, dtype=torch.bool), extras)


def test_reward_terms_losses_and_throughput_hand_computed(tmp_path) -> None:
    logger = StageLogger({"algorithm": {}, "num_steps_per_env": 5}, num_envs=2, device="cpu", log_dir=str(tmp_path))
    step(logger, **{"reward/goal": [1.0, 3.0]})  # nothing is kept before a writer is named
    logger.log_into({"class_name": "tests.pipeline.test_stage_logger:ListWriter", "label": "run-1"})
    writer = logger.sink
    assert isinstance(writer, LogWriter) and writer.label == "run-1" and writer.log_dir == str(tmp_path)
    # per-step env means 2, 4, 6 -> 4 over the iteration; "reward/collision" 0, -150, 0 -> -50
    for goal, collision in (([1.0, 3.0], [0.0, 0.0]), ([4.0, 4.0], [-150.0, -150.0]), ([6.0, 6.0], [0.0, 0.0])):
        step(logger, **{"reward/goal": goal, "reward/collision": collision})
    logger.log(it=7, loss_dict={"critic": torch.tensor(0.5), "actor": -1.25}, learning_rate=1e-3,
               collect_time=1.0, learn_time=0.5, steps=30, start_it=0, total_it=9, rnd_weight=None)
    got = {tag: (value, it) for tag, value, it in writer.rows}
    assert got["reward/goal"] == (pytest.approx(4.0), 7) and got["reward/collision"] == (pytest.approx(-50.0), 7)
    assert got["Loss/critic"] == (0.5, 7) and got["Loss/actor"] == (-1.25, 7)
    assert got["Loss/learning_rate"] == (pytest.approx(1e-3), 7)
    assert got["Perf/total_fps"] == (pytest.approx(20.0), 7)  # 30 steps in 1.5 s
    assert "Policy/mean_std" not in got  # the off-policy runner's policies have none
    assert logger.losses == {"critic": 0.5, "actor": -1.25}
    # the sums restart each iteration; the default step count is rsl_rl's num_steps_per_env x num_envs
    writer.rows.clear()
    step(logger, **{"reward/goal": [10.0, 10.0]})
    logger.log(it=8, loss_dict={}, learning_rate=1e-3, collect_time=0.25, learn_time=0.25,
               action_std=torch.tensor([0.2, 0.4]))
    got = {tag: value for tag, value, _ in writer.rows}
    assert got["reward/goal"] == pytest.approx(10.0) and "reward/collision" not in got
    assert got["Perf/total_fps"] == pytest.approx(20.0) and got["Policy/mean_std"] == pytest.approx(0.3)
    logger.flush()
    assert writer.flushes == 1 and not writer.stopped
    logger.close()
    assert writer.stopped and writer.flushes == 2 and logger.sink is None
