"""The train stage's on-policy runner: rsl-rl-lib's algorithm, storage and logger, advanced one rollout + update
at a time.

conf/algo/ppo.yaml names it (``runner.class_name: pipeline.runners.on_policy:OnPolicyRunner``); any on-policy
algorithm rsl_rl can run (``algorithm.class_name``) runs through it unchanged, and trains on shaped rewards:
the rollout is rsl_rl's (act, env step, ``process_env_step``, ``compute_returns``, ``update``) with each env step
held back until the next is known (``pipeline.runners.holdback``), so ``process_env_step`` gets step t with
its shaped reward r~_t. A rollout is ``num_steps_per_env`` env steps; the last is look-ahead only, so the
algorithm's storage holds ``num_steps_per_env - 1`` steps.

It composes rsl_rl's pieces rather than inheriting its OnPolicyRunner: that class's ``learn()`` runs a rollout
that skips the shaping, and its ``load()`` unpickles (``torch.load(weights_only=False)``). Holding the
algorithm, its storage and a logger, this runner has only the ``StageRunner`` methods, so neither is in reach.
"""

from __future__ import annotations

import time
from typing import Any

import torch
from omegaconf import DictConfig
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import check_nan, resolve_callable

from envs.config import is_int, require
from pipeline.precision import update_context
from pipeline.runners.holdback import TERMINAL_OBS_GROUP, HoldBack, env_step
from pipeline.runners.stage_logger import StageLogger
from pipeline.runners.train_cfg import TrainSpec, bind, build_train_cfg


class OnPolicyRunner:
    """rsl_rl's on-policy algorithm (with its rollout storage) and logger behind the train stage's interface
    (``pipeline.runners.StageRunner``)."""

    @classmethod
    def for_stage(cls, env, cfg: DictConfig, device: str, spec: TrainSpec | None = None) -> OnPolicyRunner:
        """The runner for the composed config `cfg` from `spec` (the run's, from `train_cfg`; None: made here by
        `train_cfg`), logging through a StageLogger that writes through the writer the stage names (`log_into`)."""
        spec = spec or cls.train_cfg(cfg.algo, cfg.shaping, int(cfg.train.num_envs))
        return cls(env, spec, log_dir=str(cfg.train.run_dir), device=device, precision=str(cfg.train.precision))

    @property
    def losses(self) -> dict[str, float]:
        """The last update's losses (empty before the first)."""
        return self.logger.losses

    @staticmethod
    def train_cfg(algo_cfg: Any, shaping_cfg: Any, num_envs: int) -> TrainSpec:
        """rsl_rl's train cfg, checked and bound (the run's one Shaping); `mini_batch_size` (the paper's batch of
        32) sets num_mini_batches per rollout."""
        cfg = build_train_cfg(algo_cfg)
        steps = cfg.get("num_steps_per_env")
        require(is_int(steps) and steps >= 2, "algo.num_steps_per_env", steps,
                "must be an integer >= 2 (the last env step of a rollout is look-ahead)")
        size = cfg.pop("mini_batch_size", None)
        if size:
            per_rollout = num_envs * (steps - 1)
            cfg["algorithm"]["num_mini_batches"] = max(1, per_rollout // int(size))
        for part in ("actor", "critic"):
            model = resolve_callable(cfg.get(part, {}).get("class_name", "rsl_rl.models:MLPModel"))
            # a recurrent model's hidden state would be reset one step late under the hold-back
            require(not getattr(model, "is_recurrent", False), f"algo.{part}.class_name",
                    cfg[part]["class_name"], "must name a feed-forward model (recurrent ones are not supported)")
        return bind(cfg, shaping_cfg)

    def __init__(self, env, spec: TrainSpec, log_dir: str | None = None, device: str = "cpu",
                 precision: str = "fp32") -> None:
        """rsl_rl's algorithm over a storage of ``num_steps_per_env - 1`` steps, given the spec's shaping only as
        a critic hook (``value_shaping = True``); `precision` is the updates' (pipeline.precision)."""
        self.env, self.device, self.precision = env, device, precision
        self.rollout_steps = int(spec.cfg["num_steps_per_env"])
        self.shaping = spec.shaping
        # one process, one device: rsl_rl's multi-GPU setup is not used (multi_gpu None, as its runner sets it)
        self.cfg = {**spec.cfg, "num_steps_per_env": self.rollout_steps - 1, "multi_gpu": None}
        self.alg = spec.alg_class.construct_algorithm(env.get_observations(), env, self.cfg, device)
        self.storage: RolloutStorage = self.alg.storage
        """The algorithm's rollout storage (``num_steps_per_env - 1`` steps: what process_env_step fills)."""
        self.holdback = HoldBack(self.shaping)
        # the one logging path (rsl_rl's Logger seam); for_stage names its folder and the stage its writer
        self.logger = StageLogger(self.cfg, env.num_envs, device, log_dir=log_dir)
        self.current_learning_iteration = 0
        """Rollouts + updates so far: the step of the logger's metrics."""

    def advance(self) -> None:
        """One rollout of num_steps_per_env env steps (held back, shaped, stored), then one update."""
        obs = self.env.get_observations().to(self.device)
        self.alg.train_mode()
        start = time.time()
        with torch.inference_mode():
            for _ in range(self.rollout_steps):
                actions = self.alg.act(obs)
                # the algorithm's record of this step (s_t, a_t, V(s_t), log-prob) waits with the step
                held, self.alg.transition = self.alg.transition, RolloutStorage.Transition()
                state = obs[TERMINAL_OBS_GROUP]
                obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                if self.cfg.get("check_for_nan", True):
                    check_nan(obs, rewards, dones)
                obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                step = env_step(state, actions, obs[TERMINAL_OBS_GROUP], rewards, dones, extras)
                out = self.holdback.push(step, (held, obs, dones, extras))
                if out is not None:
                    shaped, (transition, returned, step_dones, step_extras) = out
                    self.alg.transition = transition
                    self.alg.process_env_step(returned, shaped["rewards"], step_dones, step_extras)
                self.logger.process_env_step(rewards, dones, extras)
            # the last step is look-ahead only: its observation s_T bootstraps, its done and returned
            # observation complete a value shaping's L_T
            lookahead, (held, returned, _, _) = self.holdback.drop()
            collect_time = time.time() - start
            start = time.time()
            if self.shaping.shapes_values:
                self.alg.compute_returns(held.observations, {"dones": lookahead["dones"],
                                                             "next_obs": returned[TERMINAL_OBS_GROUP]})
            else:
                self.alg.compute_returns(held.observations)
        with update_context(self.precision, self.device):
            loss_dict = self.alg.update()
        learn_time = time.time() - start
        self.logger.log(it=self.current_learning_iteration, collect_time=collect_time, learn_time=learn_time,
                        loss_dict=loss_dict, learning_rate=self.alg.learning_rate,
                        action_std=self.alg.get_policy().output_std,
                        steps=self.rollout_steps * self.env.num_envs)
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
