"""Runners the train stage drives, named by conf/algo/<name>.yaml's runner.class_name.

- `pipeline.runners.on_policy:OnPolicyRunner`: rsl-rl-lib's on-policy algorithms (PPO), their storage and logger,
  composed (its OnPolicyRunner is not inherited);
- `pipeline.runners.off_policy_runner:OffPolicyRunner`: ours, in its style (DDPG, TD3, SAC).

Both implement `StageRunner`, what the train stage needs to train, checkpoint, resume and export any algorithm.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch
from omegaconf import DictConfig

from pipeline.runners.off_policy_runner import OffPolicyAlgorithm, OffPolicyRunner
from pipeline.runners.stage_logger import StageLogger
from pipeline.runners.train_cfg import TrainSpec


class StageRunner(Protocol):
    logger: StageLogger
    """The one logging path (rsl_rl's Logger seam); `logger.log_into(...)` names its writer."""

    @property
    def losses(self) -> dict[str, float]:
        """The last update's losses (empty before the first)."""

    @classmethod
    def for_stage(cls, env, cfg: DictConfig, device: str, spec: TrainSpec | None = None) -> StageRunner:
        """Build from `spec` (the run's `train_cfg`; None: `train_cfg` of cfg.algo, cfg.shaping) and cfg.train."""

    @staticmethod
    def train_cfg(algo_cfg: Any, shaping_cfg: Any, num_envs: int) -> TrainSpec:
        """The runner's train cfg, checked, and the run's one Shaping bound to it (raises ConfigError, or
        ValueError/TypeError for a bad algo or shaping config)."""

    def advance(self) -> None:
        """Train a little: one rollout + update, or a chunk of off-policy steps."""

    def modules(self) -> list[torch.nn.Module]: ...

    def optimizers(self) -> list[torch.optim.Optimizer]: ...

    def state(self) -> dict[str, Any]:
        """Everything to resume from: tensors, numbers, strings and plain containers only."""

    def restore(self, state: dict[str, Any]) -> None: ...

    def policy(self) -> torch.nn.Module:
        """A deterministic CPU copy of the current policy (obs [N, num_obs] -> actions [N, num_actions])."""


__all__ = ["OffPolicyAlgorithm", "OffPolicyRunner", "StageLogger", "StageRunner", "TrainSpec"]
