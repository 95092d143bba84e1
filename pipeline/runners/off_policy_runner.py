"""Off-policy runner over rsl_rl's VecEnv, parallel to rsl_rl's OnPolicyRunner: DDPG, TD3, SAC or any algorithm
with the `OffPolicyAlgorithm` interface, named by ``algorithm.class_name``.

Building and running it for our env::

    import envs
    from pipeline.algorithms.ddpg import build_ddpg_train_cfg
    from pipeline.runners import OffPolicyRunner

    env = envs.make(env_cfg, num_envs=1, seed=0)
    torch.manual_seed(seed)  # networks, noise, warm-up actions and sampling all draw from torch's RNG
    runner = OffPolicyRunner(env, build_ddpg_train_cfg(algo_cfg, shaping_cfg), log_dir=None)
    runner.add_episode_callback(lambda record: print(record))  # return False to stop learning
    runner.learn(num_episodes=1000)  # or num_env_steps=...; both count from where the runner stands
    runner.save("ddpg.pt")

Train cfg keys (``conf/algo/ddpg.yaml``): ``algorithm`` (class_name + DDPG arguments, ``batch_size``
and ``buffer_size`` build the replay buffer), ``actor`` / ``critic`` (network arguments),
``obs_groups``, ``num_warmup_steps`` (env steps of uniform random actions before the policy acts and
updates start), ``updates_per_step`` (gradient updates per vector env step, i.e. per env step with
one env), ``save_interval`` (episodes between ``model_<episodes>.pt`` files; only with a log_dir).
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable
from typing import Any, Protocol

import torch
from omegaconf import DictConfig
from rsl_rl.env import VecEnv
from rsl_rl.utils import check_nan, resolve_callable
from tensordict import TensorDict

from envs.config import is_int, require
from pipeline.algorithms import build_train_cfg
from pipeline.runners.stage_logger import StageLogger


class OffPolicyAlgorithm(Protocol):
    """What the runner needs of an off-policy algorithm (pipeline.algorithms.ddpg:DDPG is one)."""

    learning_rate: float

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> OffPolicyAlgorithm: ...

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Exploration actions; records s_t, a_t for process_env_step."""

    def act_random(self, obs: TensorDict) -> torch.Tensor:
        """Uniform random actions (warm-up); records s_t, a_t."""

    def act_inference(self, obs: TensorDict) -> torch.Tensor: ...

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None: ...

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


EpisodeCallback = Callable[[dict], "bool | None"]
"""Called once per finished episode with its record; returning False stops learning after this step."""


class OffPolicyRunner:
    """Off-policy runner: warm-up, acting with exploration noise, replay updates, episode records."""

    alg: OffPolicyAlgorithm
    """The off-policy algorithm."""

    @classmethod
    def for_stage(cls, env: VecEnv, cfg: DictConfig, device: str) -> OffPolicyRunner:
        """The runner for the composed config `cfg` (algo + shaping), advanced train.off_policy_chunk_steps vector
        steps at a time by the train stage."""
        runner = cls(env, build_train_cfg(cfg.algo, cfg.shaping), log_dir=None, device=device)
        runner.chunk = int(cfg.train.off_policy_chunk_steps) * env.num_envs
        runner.logger = StageLogger(runner.cfg, env.num_envs, device, log_dir=str(cfg.train.run_dir))
        return runner

    @property
    def losses(self) -> dict[str, float]:
        """The last learn() call's mean losses per update (empty before updates start)."""
        return self.logger.losses

    @staticmethod
    def train_cfg(algo_cfg: Any, shaping_cfg: Any, num_envs: int) -> dict[str, Any]:
        """The train cfg this runner is built from (the train stage checks it before anything runs)."""
        cfg = build_train_cfg(algo_cfg, shaping_cfg)
        # the loop below would take these as given: 0 updates per step trains nothing, without a word
        for key, low in (("updates_per_step", 1), ("num_warmup_steps", 0), ("save_interval", 0)):
            value = cfg.get(key, low)
            require(is_int(value) and value >= low, f"algo.{key}", value, f"must be an integer >= {low}")
        return cfg

    def advance(self) -> None:
        """train.off_policy_chunk_steps vector steps of acting and updating."""
        self.learn(num_env_steps=self.chunk)

    def modules(self) -> list[torch.nn.Module]:
        return self.alg.modules()

    def optimizers(self) -> list[torch.optim.Optimizer]:
        return self.alg.optimizers()

    _COUNTERS = ("env_steps", "num_episodes", "num_updates", "iteration")

    def state(self) -> dict[str, Any]:
        return {"alg": self.alg.save(), **{k: getattr(self, k) for k in self._COUNTERS}}

    def restore(self, state: dict[str, Any]) -> None:
        self.alg.load(state["alg"], None, True)
        for k in self._COUNTERS:
            setattr(self, k, state.get(k, 0))  # "iteration" (the log step) is absent from older checkpoints

    def policy(self) -> torch.nn.Module:
        """A deterministic CPU copy of the current policy: obs tensor [N, num_obs] -> actions [N, num_actions]."""
        return copy.deepcopy(self.alg.get_policy()).cpu().eval()

    def __init__(self, env: VecEnv, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
        """Construct the runner and the algorithm named by ``train_cfg["algorithm"]["class_name"]``."""
        self.env = env
        self.cfg = train_cfg
        self.log_dir = log_dir
        self.device = device
        obs = self.env.get_observations()
        alg_class = resolve_callable(self.cfg["algorithm"]["class_name"])
        self.alg = alg_class.construct_algorithm(obs, self.env, self.cfg, self.device)
        self.num_warmup_steps = int(self.cfg.get("num_warmup_steps", 0))
        self.updates_per_step = int(self.cfg.get("updates_per_step", 1))
        self.save_interval = int(self.cfg.get("save_interval", 0))

        # Counters (saved in checkpoints)
        self.env_steps = 0
        """Transitions collected so far (vector steps x num_envs)."""
        self.num_episodes = 0
        """Episodes finished so far."""
        self.num_updates = 0
        """Gradient updates so far."""
        self.iteration = 0
        """learn() calls so far: the step of the logger's metrics, as rsl_rl's iteration is."""

        self.episode_callbacks: list[EpisodeCallback] = []
        # the same logging path as rsl_rl's OnPolicyRunner; it writes once a writer is named (log_into)
        self.logger = StageLogger(self.cfg, self.env.num_envs, device, log_dir=log_dir)

    def add_episode_callback(self, callback: EpisodeCallback) -> None:
        """Register ``callback(record)``, called per finished episode.

        The record holds ``episode`` (0-based index), ``env_steps`` (total at the episode's end) and the env's
        totals of the episode (``extras["episode"]``): ``return``, ``length``, ``goals``, ``collision``.
        """
        self.episode_callbacks.append(callback)

    def learn(self, num_env_steps: int | None = None, num_episodes: int | None = None) -> None:
        """Collect and learn for ``num_env_steps`` more env steps or ``num_episodes`` more episodes.

        Raises:
            ValueError: Unless exactly one budget is given and it is positive.
        """
        budgets = {"num_env_steps": num_env_steps, "num_episodes": num_episodes}
        given = {k: v for k, v in budgets.items() if v is not None}
        if len(given) != 1 or next(iter(given.values())) <= 0:
            raise ValueError(f"learn() got {budgets}; allowed: exactly one of them, a positive integer.")
        stop_steps = self.env_steps + num_env_steps if num_env_steps is not None else None
        stop_episodes = self.num_episodes + num_episodes if num_episodes is not None else None

        obs = self.env.get_observations().to(self.device)
        self.alg.train_mode()
        loss_sums: dict[str, torch.Tensor] = {}
        num_losses, steps_before, learn_time, start = 0, self.env_steps, 0.0, time.perf_counter()
        while True:
            # Act: uniform random during warm-up, then the policy with exploration noise
            with torch.no_grad():
                act = self.alg.act_random if self.env_steps < self.num_warmup_steps else self.alg.act
                actions = act(obs)
                obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                if self.cfg.get("check_for_nan", True):
                    check_nan(obs, rewards, dones)
                obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                self.alg.process_env_step(obs, rewards, dones, extras)
                self.logger.process_env_step(rewards, dones, extras)
            self.env_steps += self.env.num_envs

            # Learn: updates_per_step updates once warm-up is over and the buffer holds a batch
            if self.env_steps >= self.num_warmup_steps and self.alg.can_update:
                t_update = time.perf_counter()
                for _ in range(self.updates_per_step):
                    for key, value in self.alg.update().items():
                        loss_sums[key] = loss_sums[key] + value if key in loss_sums else value
                    num_losses += 1
                    self.num_updates += 1
                learn_time += time.perf_counter() - t_update

            keep_going = self._record_episodes(dones, extras, stop_episodes)
            if not keep_going:
                break
            if stop_steps is not None and self.env_steps >= stop_steps:
                break
            if stop_episodes is not None and self.num_episodes >= stop_episodes:
                break
        # one log per learn() call, as rsl_rl's runner logs one per iteration (losses: mean per update)
        elapsed = time.perf_counter() - start
        self.logger.log(it=self.iteration, loss_dict={k: v / num_losses for k, v in loss_sums.items()},
                        learning_rate=self.alg.learning_rate, collect_time=elapsed - learn_time,
                        learn_time=learn_time, steps=self.env_steps - steps_before)
        self.iteration += 1
        if self.log_dir is not None:
            self.save(os.path.join(self.log_dir, f"model_{self.num_episodes}.pt"))

    def _record_episodes(self, dones: torch.Tensor, extras: dict, stop_episodes: int | None) -> bool:
        """Emit a record per finished episode from the env's totals (extras["episode"]); False if a callback stops.

        The env counts episode totals once; the runner only numbers the episodes and hands them on.
        """
        if not bool(dones.any()):
            return True
        ep = {k: v.tolist() for k, v in extras["episode"].items()}  # in the order of dones.nonzero()
        keep_going = True
        for j in range(len(ep["return"])):
            if stop_episodes is not None and self.num_episodes >= stop_episodes:
                break
            record = {
                "episode": self.num_episodes,
                "env_steps": self.env_steps,
                "return": ep["return"][j],
                "length": int(ep["length"][j]),
                "goals": int(ep["goals"][j]),
                "collision": bool(ep["collision"][j]),
            }
            self.num_episodes += 1
            for callback in self.episode_callbacks:
                keep_going &= callback(record) is not False
            if (
                self.log_dir is not None
                and self.save_interval > 0
                and self.num_episodes % self.save_interval == 0
            ):
                self.save(os.path.join(self.log_dir, f"model_{self.num_episodes}.pt"))
        return keep_going

    def save(self, path: str, infos: dict | None = None) -> None:
        """Save models, optimizers, noise, counters and RNG states (not the replay buffer), atomically.

        Everything saved is a tensor, number, string or plain container (``infos`` must be too), so that
        ``load`` reads it with ``weights_only=True``: a checkpoint cannot run code.
        """
        saved_dict = self.alg.save()
        saved_dict["env_steps"] = self.env_steps
        saved_dict["num_episodes"] = self.num_episodes
        saved_dict["num_updates"] = self.num_updates
        saved_dict["iteration"] = self.iteration
        saved_dict["rng_state"] = {
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        }
        saved_dict["infos"] = infos
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        # Write to a temporary file, then rename: a killed run never leaves a torn checkpoint
        tmp_path = f"{path}.tmp"
        torch.save(saved_dict, tmp_path)
        os.replace(tmp_path, path)

    def load(
        self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
    ) -> dict | None:
        """Load a checkpoint written by ``save``; counters and RNG states too unless ``load_cfg`` says no.

        Returns:
            The ``infos`` stored with the checkpoint.

        Raises:
            pickle.UnpicklingError: If the file holds anything but tensors, numbers, strings and containers.
        """
        # weights_only: tensors, numbers, strings and containers only; a pickled object is refused, never run
        loaded_dict = torch.load(path, weights_only=True, map_location=map_location)
        if self.alg.load(loaded_dict, load_cfg, strict):
            self.env_steps = loaded_dict["env_steps"]
            self.num_episodes = loaded_dict["num_episodes"]
            self.num_updates = loaded_dict["num_updates"]
            self.iteration = loaded_dict.get("iteration", 0)
            torch.set_rng_state(loaded_dict["rng_state"]["torch"])
            if loaded_dict["rng_state"]["cuda"] and torch.cuda.is_available():
                torch.cuda.set_rng_state_all(loaded_dict["rng_state"]["cuda"])
        return loaded_dict["infos"]

    def get_inference_policy(self, device: str | None = None) -> torch.nn.Module:
        """The deterministic policy mu(s) (a tensor of concatenated obs groups in, actions out)."""
        self.alg.eval_mode()
        return self.alg.get_policy().to(device)

    def export_policy(self, path: str) -> None:
        """Export the deterministic policy as path/policy.pt (TorchScript) and path/policy.onnx."""
        from pipeline.policy_io import export_policy

        obs = self.env.get_observations()
        num_obs = sum(obs[group].shape[-1] for group in self.cfg["obs_groups"]["actor"])
        export_policy(self.policy(), num_obs, path)
