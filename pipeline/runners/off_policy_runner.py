"""Off-policy runner over rsl_rl's VecEnv, parallel to rsl_rl's OnPolicyRunner: DDPG, TD3, SAC or any algorithm
with the `OffPolicyAlgorithm` interface, named by ``algorithm.class_name``. The train stage builds it
(``for_stage``) and advances it ``train.off_policy_chunk_steps`` vector steps at a time.

The runner owns the transitions: it builds each env step's record, holds it back one step and shapes it
(``pipeline.runners.holdback``), then stores it in the algorithm (``store``). An algorithm acts, stores and
updates; it never sees a reward-level shaping.

Train cfg keys (``conf/algo/ddpg.yaml``): ``algorithm`` (class_name + the algorithm's arguments; DDPG's
``batch_size`` and ``buffer_size`` build its replay buffer), ``actor`` / ``critic`` (network arguments),
``obs_groups``, ``num_warmup_steps`` (env steps of uniform random
actions before the policy acts and updates start), ``updates_per_step`` (gradient updates per vector env
step, i.e. per env step with one env). The shaping (``conf/shaping/*.yaml``) comes bound beside them
(``pipeline.runners.train_cfg.TrainSpec``).
"""

from __future__ import annotations

import copy
import time
from typing import Any, Protocol

import torch
from omegaconf import DictConfig
from rsl_rl.env import VecEnv
from rsl_rl.utils import check_nan, resolve_obs_groups
from tensordict import TensorDict

from envs.config import is_int, require
from pipeline.precision import update_context
from pipeline.runners.holdback import HoldBack, env_step, flat_obs
from pipeline.runners.stage_logger import StageLogger
from pipeline.runners.train_cfg import TrainSpec, bind, build_train_cfg


class OffPolicyAlgorithm(Protocol):
    """What the runner needs of an off-policy algorithm (pipeline.algorithms.ddpg:DDPG is one)."""

    learning_rate: float

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> OffPolicyAlgorithm: ...

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Exploration actions."""

    def act_random(self, obs: TensorDict) -> torch.Tensor:
        """Uniform random actions (warm-up)."""

    def store(self, transition: dict[str, torch.Tensor]) -> None:
        """Keep one shaped transition per env (``HoldBack.push``'s fields: obs, actions, rewards = r~_t,
        next_obs, terminated, dones, next_dones, next_next_obs, ...), e.g. in a replay buffer."""

    def reset(self, dones: torch.Tensor) -> None:
        """Forget per-env exploration state (e.g. correlated noise) of the envs whose episode just ended."""

    @property
    def can_update(self) -> bool: ...

    def update(self) -> dict[str, torch.Tensor]:
        """One update on a sampled batch; losses as 0-d tensors."""

    def train_mode(self) -> None: ...

    def eval_mode(self) -> None: ...

    def get_policy(self) -> torch.nn.Module:
        """The deterministic policy: obs tensor [N, num_obs] -> actions [N, num_actions] (scriptable)."""

    def modules(self) -> list[torch.nn.Module]: ...

    def optimizers(self) -> list[torch.optim.Optimizer]: ...

    def save(self) -> dict: ...

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool: ...


class OffPolicyRunner:
    """Off-policy runner: warm-up, acting with exploration noise, held-back shaped transitions, replay updates."""

    alg: OffPolicyAlgorithm
    """The off-policy algorithm."""

    @classmethod
    def for_stage(cls, env: VecEnv, cfg: DictConfig, device: str, spec: TrainSpec | None = None) -> OffPolicyRunner:
        """The runner for the composed config `cfg` from `spec` (the run's, from `train_cfg`; None: made here by
        `train_cfg`), advanced train.off_policy_chunk_steps vector steps at a time by the train stage."""
        spec = spec or cls.train_cfg(cfg.algo, cfg.shaping, int(cfg.train.num_envs))
        return cls(env, spec, device=device, chunk_steps=int(cfg.train.off_policy_chunk_steps),
                   log_dir=str(cfg.train.run_dir), precision=str(cfg.train.precision))

    @property
    def losses(self) -> dict[str, float]:
        """The last chunk's mean losses per update (empty before updates start)."""
        return self.logger.losses

    @staticmethod
    def train_cfg(algo_cfg: Any, shaping_cfg: Any, num_envs: int) -> TrainSpec:
        """The train cfg this runner is built from, checked and bound (the run's one Shaping)."""
        cfg = build_train_cfg(algo_cfg)
        # the loop below would take these as given: 0 updates per step trains nothing, without a word
        for key, low in (("updates_per_step", 1), ("num_warmup_steps", 0)):
            value = cfg.get(key, low)
            require(is_int(value) and value >= low, f"algo.{key}", value, f"must be an integer >= {low}")
        return bind(cfg, shaping_cfg)

    def __init__(
        self, env: VecEnv, spec: TrainSpec, device: str = "cpu", chunk_steps: int = 1, log_dir: str | None = None,
        precision: str = "fp32",
    ) -> None:
        """Construct the runner and the algorithm named by ``algorithm.class_name`` from the run's `spec`.

        The algorithm gets the spec's Shaping (``algorithm.shaping``) only if it declares a critic hook
        (``value_shaping = True``); the reward term is the runner's.
        """
        self.env, self.cfg, self.device = env, dict(spec.cfg), device
        self.precision = precision
        """The updates' number format (pipeline.precision): acting and storing stay float32."""
        self.chunk = int(chunk_steps) * env.num_envs
        obs = self.env.get_observations()
        self.cfg["obs_groups"] = resolve_obs_groups(obs, self.cfg["obs_groups"], ["actor", "critic"])
        self.obs_groups = list(self.cfg["obs_groups"]["actor"])
        self.alg = spec.alg_class.construct_algorithm(obs, self.env, self.cfg, self.device)
        self.holdback = HoldBack(spec.shaping)
        self.num_warmup_steps = int(self.cfg.get("num_warmup_steps", 0))
        self.updates_per_step = int(self.cfg.get("updates_per_step", 1))

        # Counters (saved in checkpoints)
        self.env_steps = 0
        """Transitions collected so far (vector steps x num_envs)."""
        self.num_updates = 0
        """Gradient updates so far."""
        self.iteration = 0
        """Chunks so far: the step of the logger's metrics, as rsl_rl's iteration is."""
        # the one logging path (rsl_rl's Logger seam); for_stage names its folder and the stage its writer
        self.logger = StageLogger(self.cfg, self.env.num_envs, device, log_dir=log_dir)

    def advance(self) -> None:
        """One chunk: train.off_policy_chunk_steps vector steps of acting, storing and updating, then one log."""
        stop_steps = self.env_steps + self.chunk
        obs = self.env.get_observations().to(self.device)
        state = flat_obs(obs, self.obs_groups).to(self.device)  # s_t; each step's s_{t+1} is the next one's s_t
        self.alg.train_mode()
        loss_sums: dict[str, torch.Tensor] = {}
        num_losses, steps_before, learn_time, start = 0, self.env_steps, 0.0, time.perf_counter()
        while self.env_steps < stop_steps:
            # Act: uniform random during warm-up, then the policy with exploration noise
            with torch.no_grad():
                act = self.alg.act_random if self.env_steps < self.num_warmup_steps else self.alg.act
                actions = act(obs)
                obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                if self.cfg.get("check_for_nan", True):
                    check_nan(obs, rewards, dones)
                obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                returned = flat_obs(obs, self.obs_groups)
                step = env_step(state, actions, returned, rewards, dones, extras)
                state = returned
                shaped = self.holdback.push(step)
                if shaped is not None:
                    self.alg.store(shaped[0])
                self.alg.reset(dones)
                self.logger.process_env_step(rewards, dones, extras)
            self.env_steps += self.env.num_envs

            # Learn: updates_per_step updates once warm-up is over and the buffer holds a batch
            if self.env_steps >= self.num_warmup_steps and self.alg.can_update:
                t_update = time.perf_counter()
                with update_context(self.precision, self.device):
                    for _ in range(self.updates_per_step):
                        for key, value in self.alg.update().items():
                            value = value.float()  # bf16: the actor's loss is a bfloat16 tensor; sum in float32
                            loss_sums[key] = loss_sums[key] + value if key in loss_sums else value
                        num_losses += 1
                        self.num_updates += 1
                learn_time += time.perf_counter() - t_update
        # one log per chunk, as rsl_rl's runner logs one per iteration (losses: mean per update)
        elapsed = time.perf_counter() - start
        self.logger.log(it=self.iteration, loss_dict={k: v / num_losses for k, v in loss_sums.items()},
                        learning_rate=self.alg.learning_rate, collect_time=elapsed - learn_time,
                        learn_time=learn_time, steps=self.env_steps - steps_before)
        self.iteration += 1

    def modules(self) -> list[torch.nn.Module]:
        return self.alg.modules()

    def optimizers(self) -> list[torch.optim.Optimizer]:
        return self.alg.optimizers()

    _COUNTERS = ("env_steps", "num_updates", "iteration")

    def state(self) -> dict[str, Any]:
        # the step still held back belongs to the next chunk: without it a resumed run would lose a transition
        return {"alg": self.alg.save(), "holdback": self.holdback.state(),
                **{k: getattr(self, k) for k in self._COUNTERS}}

    def restore(self, state: dict[str, Any]) -> None:
        self.alg.load(state["alg"], None, True)
        self.holdback.restore(state.get("holdback"))
        for k in self._COUNTERS:
            setattr(self, k, state.get(k, 0))  # "iteration" (the log step) is absent from older checkpoints

    def policy(self) -> torch.nn.Module:
        """A deterministic CPU copy of the current policy: obs tensor [N, num_obs] -> actions [N, num_actions]."""
        return copy.deepcopy(self.alg.get_policy()).cpu().eval()
