"""The train stage's on-policy runner: rsl-rl-lib's OnPolicyRunner, advanced one rollout + update at a time.

conf/algo/ppo.yaml names it (``runner.class_name: pipeline.runners.on_policy:OnPolicyRunner``); any on-policy
algorithm rsl_rl can run (``algorithm.class_name``) runs through it unchanged.
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig
from rsl_rl.runners import OnPolicyRunner as RslOnPolicyRunner

from envs.config import to_dict
from pipeline.algorithms import build_train_cfg
from pipeline.runners.stage_logger import StageLogger


class OnPolicyRunner(RslOnPolicyRunner):
    """rsl_rl's runner with the train stage's interface (``pipeline.runners.StageRunner``)."""

    @classmethod
    def for_stage(cls, env, cfg: DictConfig, device: str) -> OnPolicyRunner:
        """The runner for the composed config `cfg` (algo + shaping), logging through a StageLogger.

        rsl_rl's runner makes its Logger in __init__; the stage's replaces it before the first ``learn()``:
        rsl_rl's loop calls it as it would its own, and it writes through the writer `log_into` names.
        """
        runner = cls(env, cls.train_cfg(cfg.algo, cfg.shaping, int(cfg.train.num_envs)), log_dir=None, device=device)
        runner.logger = StageLogger(runner.cfg, env.num_envs, device, log_dir=str(cfg.train.run_dir))
        return runner

    @property
    def losses(self) -> dict[str, float]:
        """The last update's losses (empty before the first)."""
        return self.logger.losses

    @staticmethod
    def train_cfg(algo_cfg: Any, shaping_cfg: Any, num_envs: int) -> dict[str, Any]:
        """rsl_rl's train cfg; `mini_batch_size` (the paper's batch of 32) sets num_mini_batches per rollout."""
        algo = to_dict(algo_cfg)
        size = algo.pop("mini_batch_size", None)
        if size:
            per_rollout = num_envs * (algo["num_steps_per_env"] - 1)
            algo["algorithm"]["num_mini_batches"] = max(1, per_rollout // int(size))
        return build_train_cfg(algo, shaping_cfg)

    def advance(self) -> None:
        """One rollout and one update."""
        self.learn(num_learning_iterations=1)
        self.current_learning_iteration += 1

    def modules(self) -> list[torch.nn.Module]:
        return [self.alg.actor, self.alg.critic]

    def optimizers(self) -> list[torch.optim.Optimizer]:
        return [self.alg.optimizer]

    def state(self) -> dict[str, Any]:
        return {"alg": self.alg.save(), "iter": self.current_learning_iteration}

    def restore(self, state: dict[str, Any]) -> None:
        self.alg.load(state["alg"], None, True)
        self.current_learning_iteration = state["iter"]

    def policy(self) -> torch.nn.Module:
        """A deterministic CPU copy of the current policy: obs tensor [N, num_obs] -> actions [N, num_actions]."""
        return self.alg.get_policy().as_jit().cpu().eval()
