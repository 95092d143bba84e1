"""Stage train: PPO (rsl-rl-lib) or DDPG on the world, with a reward shaping, tracked in MLflow.

    python -m pipeline.train algo=ppo shaping=lyapunov seed=0 [experiment=smoke] [resume=true]
    python -m pipeline.train -m algo=ppo,ddpg shaping=none,lyapunov seed=0,1,2 [hydra/launcher=joblib]

Writes run_dir (artifacts/runs/<experiment>/<algo>-<shaping>-s<seed>/): checkpoint.pt (atomic, every
train.checkpoint_every episodes), run.json (the MLflow run id), and at the end config.yaml,
episodes.csv, policy.pt (TorchScript) and policy.onnx, all logged to the run's MLflow artifacts.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf
from rsl_rl.runners import OnPolicyRunner
from tqdm import tqdm

import envs
from envs.config import ConfigError, choose, require, to_dict
from pipeline.algorithms.ddpg import build_ddpg_train_cfg
from pipeline.algorithms.ppo import build_ppo_train_cfg
from pipeline.cli import run_stage
from pipeline.recorder import COLUMNS, EpisodeLog, EpisodeRecorder
from pipeline.runners import OffPolicyRunner
from pipeline.tracking import Tracker, check_uri, flatten, git_commit


class NaNError(RuntimeError):
    """A loss or a parameter became NaN or infinite."""


class PPOTrainer:
    """rsl-rl-lib's OnPolicyRunner, advanced one rollout + update (one iteration) at a time."""

    def __init__(self, env, cfg: DictConfig, device: str):
        train_cfg = build_ppo_train_cfg(self._mini_batched(cfg), cfg.shaping)
        self.runner = OnPolicyRunner(env, train_cfg, log_dir=None, device=device)
        update = self.runner.alg.update
        self.losses: dict[str, float] = {}

        # keep the loss dict of each update for logging (the runner hands it only to its own logger)
        def update_and_keep() -> dict[str, float]:
            self.losses = update()
            return self.losses

        self.runner.alg.update = update_and_keep

    @staticmethod
    def _mini_batched(cfg: DictConfig) -> dict[str, Any]:
        # the paper's batch of 32: num_mini_batches = transitions per rollout / mini_batch_size
        algo = to_dict(cfg.algo)
        size = algo.pop("mini_batch_size", None)
        if size:
            per_rollout = cfg.train.num_envs * (algo["num_steps_per_env"] - 1)
            algo["algorithm"]["num_mini_batches"] = max(1, per_rollout // int(size))
        return algo

    def advance(self) -> None:
        self.runner.learn(num_learning_iterations=1)
        self.runner.current_learning_iteration += 1

    def modules(self) -> list[torch.nn.Module]:
        return [self.runner.alg.actor, self.runner.alg.critic]

    def state(self) -> dict[str, Any]:
        return {"alg": self.runner.alg.save(), "iter": self.runner.current_learning_iteration}

    def load(self, state: dict[str, Any]) -> None:
        self.runner.alg.load(state["alg"], None, True)
        self.runner.current_learning_iteration = state["iter"]

    def export(self, out_dir: Path) -> None:
        self.runner.export_policy_to_jit(str(out_dir), "policy.pt")
        self.runner.export_policy_to_onnx(str(out_dir), "policy.onnx")

    def policy(self) -> torch.nn.Module:
        """A deterministic copy of the current policy: obs tensor [N, 26] -> actions [N, 2]."""
        return self.runner.alg.get_policy().as_jit().eval()


class DDPGTrainer:
    """Our OffPolicyRunner, advanced `train.ddpg_chunk_steps` vector steps at a time."""

    def __init__(self, env, cfg: DictConfig, device: str):
        self.runner = OffPolicyRunner(env, build_ddpg_train_cfg(cfg.algo, cfg.shaping), log_dir=None, device=device)
        self.chunk = int(cfg.train.ddpg_chunk_steps) * env.num_envs
        self.losses: dict[str, float] = {}
        self.runner.add_episode_callback(self._keep_losses)

    def _keep_losses(self, record: dict) -> None:
        if record.get("losses"):
            self.losses = {k: float(v) for k, v in record["losses"].items()}

    def advance(self) -> None:
        self.runner.learn(num_env_steps=self.chunk)

    def modules(self) -> list[torch.nn.Module]:
        return [self.runner.alg.actor, self.runner.alg.critic]

    _COUNTERS = ("env_steps", "num_episodes", "num_updates")

    def state(self) -> dict[str, Any]:
        return {"alg": self.runner.alg.save(), **{k: getattr(self.runner, k) for k in self._COUNTERS}}

    def load(self, state: dict[str, Any]) -> None:
        self.runner.alg.load(state["alg"], None, True)
        for k in self._COUNTERS:
            setattr(self.runner, k, state[k])

    def export(self, out_dir: Path) -> None:
        self.runner.export_policy_to_jit(str(out_dir), "policy.pt")
        self.runner.export_policy_to_onnx(str(out_dir), "policy.onnx")

    def policy(self) -> torch.nn.Module:
        """A deterministic copy of the current policy: obs tensor [N, 26] -> actions [N, 2]."""
        return self.runner._cpu_policy()


TRAINERS = {"ppo": PPOTrainer, "ddpg": DDPGTrainer}


def validate(cfg: DictConfig) -> None:
    """Every check a user can fail, before any MLflow run or file exists."""
    choose(TRAINERS, "algo", cfg.algo.name)
    t = cfg.train
    budgets = {k: t[k] for k in ("episodes", "env_steps") if t[k] is not None}
    require(len(budgets) == 1, "train.episodes", t.episodes, "set exactly one of train.episodes, train.env_steps")
    key, value = next(iter(budgets.items()))
    require(isinstance(value, int) and value > 0, f"train.{key}", value, "must be an integer > 0")
    require(isinstance(t.num_envs, int) and t.num_envs > 0, "train.num_envs", t.num_envs, "must be an integer > 0")
    require(t.checkpoint_every > 0, "train.checkpoint_every", t.checkpoint_every, "must be an integer > 0")
    envs.World.from_cfg(cfg.env)
    builder = build_ppo_train_cfg if cfg.algo.name == "ppo" else build_ddpg_train_cfg
    try:
        builder(cfg.algo, cfg.shaping)
    except ConfigError:
        raise
    except ValueError as err:  # the algorithm's own checks (e.g. eta outside [0, 1])
        raise ConfigError(str(err)) from None
    check_uri(cfg.tracking.uri)


def _atomic_save(obj: Any, path: Path) -> None:
    # write beside, fsync, then rename: a kill mid-write leaves the previous checkpoint intact
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        torch.save(obj, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _finite(trainer, losses: dict[str, float]) -> bool:
    if not all(math.isfinite(v) for v in losses.values()):
        return False
    return all(bool(torch.isfinite(p).all()) for m in trainer.modules() for p in m.parameters())


Callback = Callable[[int, Callable[[], torch.nn.Module], Tracker], None]
"""on_checkpoint(episodes, policy, tracker): called after each checkpoint; may raise to stop the run
(e.g. optuna.TrialPruned, which ends the MLflow run as KILLED and is re-raised)."""


def run(cfg: DictConfig, on_checkpoint: Callback | None = None) -> dict[str, Any]:
    """Train one (algo, shaping, seed) run; returns its final figures.

    `on_checkpoint` lets a caller (the tune stage) evaluate the policy at intermediate points.
    """
    validate(cfg)
    out = Path(cfg.train.run_dir)
    ckpt_path = out / "checkpoint.pt"
    resuming = bool(cfg.resume) and ckpt_path.exists()
    if not resuming and out.exists():
        shutil.rmtree(out)  # a fresh run replaces an old one (DVC does the same to stage outputs)
    out.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(int(cfg.train.torch_threads))
    env = envs.make(cfg.env, cfg.train.num_envs, backend=cfg.backend, seed=cfg.seed, device=cfg.device)
    log = EpisodeLog()
    trainer = TRAINERS[cfg.algo.name](EpisodeRecorder(env, log), cfg, cfg.device)

    tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
    if resuming:
        state = torch.load(ckpt_path, weights_only=False)
        trainer.load(state["trainer"])
        log.rows, log.env_steps, log.wall_time = state["rows"], state["env_steps"], state["wall_time"]
        torch.set_rng_state(state["torch_rng"])
        env.gen.set_state(state["env_rng"])
        tracker.resume(state["run_id"])
    else:
        resolved = to_dict(cfg)
        tags = {"algo": cfg.algo.name, "shaping": cfg.shaping.name, "seed": str(cfg.seed),
                "experiment": cfg.experiment_name, "git_commit": git_commit(), "env": cfg.env.name}
        tracker.start(f"{cfg.algo.name}-{cfg.shaping.name}-s{cfg.seed}", tags, flatten(resolved))
        (out / "run.json").write_text(json.dumps({"run_id": tracker.run_id, "tracking_uri": cfg.tracking.uri}) + "\n")

    budget_key = "episodes" if cfg.train.episodes is not None else "env_steps"
    budget = int(cfg.train[budget_key])
    done_so_far = lambda: log.episodes if budget_key == "episodes" else log.env_steps  # noqa: E731
    logged = log.episodes  # rows already in MLflow
    next_ckpt = (log.episodes // cfg.train.checkpoint_every + 1) * cfg.train.checkpoint_every

    def checkpoint() -> None:
        nonlocal logged
        state = {"trainer": trainer.state(), "rows": log.rows, "env_steps": log.env_steps,
                 "wall_time": log.wall_time + time.perf_counter() - t0, "torch_rng": torch.get_rng_state(),
                 "env_rng": env.gen.get_state(), "run_id": tracker.run_id}
        _atomic_save(state, ckpt_path)
        # the store gets the episodes the checkpoint holds, so a resumed run logs none twice
        for row in log.rows[logged:]:
            rec = dict(zip(COLUMNS, row))
            tracker.metrics({"train/episode_return": rec["return"], "train/episode_length": rec["length"],
                             "train/goals": rec["goals"], "train/collision": rec["collision"],
                             "train/env_steps": rec["env_steps"]}, step=rec["episode"])
        logged = len(log.rows)
        tracker.flush()

    t0 = time.perf_counter()
    bar = tqdm(total=budget, initial=min(done_so_far(), budget), unit=budget_key[:-1] if budget_key == "episodes"
               else "step", desc=f"{cfg.algo.name}/{cfg.shaping.name}/s{cfg.seed}", file=sys.stderr,
               disable=not cfg.train.progress)
    steps_at_start = log.env_steps
    try:
        while done_so_far() < budget:
            before = done_so_far()
            try:
                trainer.advance()
            except envs.NaNActionError:
                trainer.losses = {"nan": math.nan}  # DDPG diverged between two checks: its actions are NaN
            if not _finite(trainer, trainer.losses):
                raise NaNError(
                    f"training stopped at episode {log.episodes}: a loss or parameter became NaN; the last good "
                    f"checkpoint is {ckpt_path} and the MLflow run {tracker.run_id} is marked FAILED."
                )
            if trainer.losses:
                tracker.metrics({f"losses/{k}": v for k, v in trainer.losses.items()}, step=log.episodes)
            bar.update(min(done_so_far(), budget) - min(before, budget))
            recent = [r[2] for r in log.rows[-20:]]
            rate = (log.env_steps - steps_at_start) / max(time.perf_counter() - t0, 1e-9)
            bar.set_postfix(steps_s=f"{rate:,.0f}", ret=f"{sum(recent) / max(len(recent), 1):.1f}")
            if budget_key == "episodes" and next_ckpt <= log.episodes < budget:
                checkpoint()
                if on_checkpoint is not None:
                    on_checkpoint(log.episodes, trainer.policy, tracker)
                next_ckpt = (log.episodes // cfg.train.checkpoint_every + 1) * cfg.train.checkpoint_every
        bar.close()
        if budget_key == "episodes":
            del log.rows[budget:]  # the last rollout may finish a few more episodes than the budget
        checkpoint()
        _write_outputs(cfg, out, log, trainer)
        tracker.artifacts(out / f for f in ("config.yaml", "episodes.csv", "checkpoint.pt", "policy.pt", "policy.onnx"))
    except NaNError as err:
        tracker.finish("FAILED")
        print(f"error: {err}", file=sys.stderr)
        sys.exit(3)
    except BaseException as err:
        # the tracker always closes: Ctrl-C or a caller's stop (a pruned trial) marks the run KILLED,
        # any other error FAILED
        stopped = isinstance(err, KeyboardInterrupt) or type(err).__name__ == "TrialPruned"
        tracker.finish("KILLED" if stopped else "FAILED")
        raise
    tracker.finish("FINISHED")
    returns = [r[2] for r in log.rows]
    tail = returns[-100:]
    return {"run_dir": str(out), "run_id": tracker.run_id, "episodes": log.episodes, "env_steps": log.env_steps,
            "final_return_mean100": sum(tail) / max(len(tail), 1),
            "wall_time_s": round(log.wall_time + time.perf_counter() - t0, 1)}


def _write_outputs(cfg: DictConfig, out: Path, log: EpisodeLog, trainer) -> None:
    (out / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        w.writerows(log.rows)
    trainer.export(out)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage(run, cfg)


if __name__ == "__main__":
    main()
