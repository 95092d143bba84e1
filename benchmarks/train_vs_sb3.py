"""Training throughput and time-to-solve: our PPO / DDPG (pipeline.train) vs Stable-Baselines3 PPO / DDPG on
the same world through our gymnasium wrapper, A/B interleaved, each run in its own subprocess.

    python benchmarks/train_vs_sb3.py [--quick] [--algos ppo ddpg] [--repeats 3] [--solve-repeats 3 1]
        [--target 0.8] [--ppo-cap 300] [--ddpg-cap 480] [--json out.json]

Two phases, each interleaved ours, SB3, ours, SB3, ... with seeds 0, 1, 2, ... (pair i: both sides seed i):
1. throughput: a fixed env-step budget, no evaluation. env-steps/s is taken over a window that skips the
   first update cycle (PPO: one rollout + update; DDPG: the random warm-up), from timestamps the worker
   takes at the same point of each side's loop (after each PPO update; every train.ddpg_chunk_steps = 64
   DDPG vector steps, where our trainer hands back control). A profile of the same window splits the wall
   time into env, act, learn, backward, optimizer, logging and other, by timers wrapped around the
   libraries' own methods (exclusive: a nested timer is taken out of its parent).
2. time-to-solve: train until the deterministic policy's success rate, evaluated every `--eval-every` env
   steps (checked at those same timestamps) with `pipeline.evaluate.rollout` on the same seed and episodes
   for both sides, reaches `--target`, or until the side's wall-clock cap. The clock stops while
   evaluating; the time reported is training time from the first update cycle's start (start-up is its
   own column).

Hyper-parameters come from our composed config (conf/algo/*.yaml) and are mapped onto SB3's arguments, so
both sides train with the same numbers; the table written next to the results lists both. Ours trains with
`shaping=none` (SB3 has no Lyapunov shaping) on its batched engine; SB3 steps 16 gym envs in a DummyVecEnv,
the gym env on the batched engine (its default). Writes the section "train" of reports/benchmarks.md.
"""

from __future__ import annotations

import time

_T_PROCESS = time.perf_counter()  # start-up is measured from here: imports count

import argparse
import importlib.util
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import (
    ENV_ID,
    ROOT,
    Profile,
    command_line,
    emit,
    machine_line,
    markdown_table,
    median,
    pin_threads,
    run_worker,
    spread,
    write_section,
)

CATEGORIES = ("env", "act", "learn", "backward", "optimizer", "logging")
EVAL_SEED = 100_000  # the evaluate stage's seed_offset: a range no training run uses
TARGETS = {"ppo": 3.0, "ddpg": 2.0}  # the issue's env-steps/s ratios, ours / SB3

# Where each side's time goes: (module, class or None for a module attribute, method, category)
PROFILE_OURS = [
    ("envs.nav_env", "NavVecEnv", "step", "env"),
    ("pipeline.recorder", "EpisodeRecorder", "step", "logging"),
    ("pipeline.tracking", "Tracker", "metrics", "logging"),
    ("pipeline.tracking", "Tracker", "flush", "logging"),
    ("pipeline.train", None, "_atomic_save", "logging"),
    ("pipeline.algorithms.ppo", "ShapedPPO", "act", "act"),
    ("pipeline.algorithms.ppo", "ShapedPPO", "process_env_step", "act"),
    ("pipeline.algorithms.ppo", "ShapedPPO", "compute_returns", "learn"),
    ("pipeline.algorithms.ppo", "ShapedPPO", "update", "learn"),
    ("pipeline.algorithms.ddpg", "DDPG", "act", "act"),
    ("pipeline.algorithms.ddpg", "DDPG", "act_random", "act"),
    ("pipeline.algorithms.ddpg", "DDPG", "process_env_step", "act"),
    ("pipeline.algorithms.ddpg", "DDPG", "update", "learn"),
]
PROFILE_SB3 = [
    ("envs.nav_env", "NavVecEnv", "step", "env"),
    ("stable_baselines3.common.vec_env.dummy_vec_env", "DummyVecEnv", "step_wait", "env"),
    ("stable_baselines3.common.monitor", "Monitor", "step", "logging"),
    ("stable_baselines3.common.logger", "Logger", "record", "logging"),
    ("stable_baselines3.common.logger", "Logger", "dump", "logging"),
    ("stable_baselines3.common.base_class", "BaseAlgorithm", "_update_info_buffer", "logging"),
    ("stable_baselines3.common.policies", "ActorCriticPolicy", "forward", "act"),
    ("stable_baselines3.common.buffers", "RolloutBuffer", "add", "act"),
    ("stable_baselines3.common.buffers", "RolloutBuffer", "compute_returns_and_advantage", "learn"),
    ("stable_baselines3", "PPO", "train", "learn"),
    ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_sample_action", "act"),
    ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_store_transition", "act"),
    ("stable_baselines3", "DDPG", "train", "learn"),
]
PROFILE_TORCH = [("torch", "Tensor", "backward", "backward"), ("torch.optim", "Adam", "step", "optimizer")]


# ----------------------------------------------------------------------------------------------------------
# Shared configuration


def compose_cfg(algo: str, overrides: list[str]):
    """Our composed config for `algo` (plus e.g. experiment=smoke), as pipeline.train reads it."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[f"algo={algo}", *overrides])


def shared_hparams(cfg) -> dict[str, Any]:
    """The numbers both sides train with, read from our config (conf/algo/<algo>.yaml and train.num_envs)."""
    a, n = cfg.algo, int(cfg.train.num_envs)
    alg = a.algorithm
    if a.name == "ppo":
        steps = int(a.num_steps_per_env) - 1  # ours: the last env step of a rollout is look-ahead only
        mini = int(alg.num_mini_batches)
        if cfg.algo.get("mini_batch_size"):
            mini = max(1, n * steps // int(a.mini_batch_size))
        return {
            "num_envs": n,
            "n_steps": steps,
            "batch_size": n * steps // mini,
            "n_epochs": int(alg.num_learning_epochs),
            "learning_rate": float(alg.learning_rate),
            "betas": [float(b) for b in alg.betas],
            "gamma": float(alg.gamma),
            "gae_lambda": float(alg.lam),
            "clip_range": float(alg.clip_param),
            "clip_range_vf": float(alg.clip_param) if alg.use_clipped_value_loss else None,
            "ent_coef": float(alg.entropy_coef),
            "vf_coef": float(alg.value_loss_coef),
            "max_grad_norm": float(alg.max_grad_norm),
            "init_std": float(a.actor.distribution_cfg.init_std),
            "pi": list(a.actor.hidden_dims),
            "vf": list(a.critic.hidden_dims),
            "activation": a.actor.activation,
        }
    return {
        "num_envs": n,
        "batch_size": int(alg.batch_size),
        "learning_rate": float(alg.learning_rate),
        "betas": [float(b) for b in alg.betas],
        "gamma": float(alg.gamma),
        "tau": float(alg.tau),
        "buffer_size": int(alg.buffer_size),
        "learning_starts": int(a.num_warmup_steps),
        "gradient_steps": int(a.updates_per_step),
        "train_freq": 1,
        "noise": dict(alg.noise),
        "pi": list(a.actor.hidden_dims),
        "qf": list(a.critic.hidden_dims),
        "activation": a.actor.activation,
    }


def _activation(name: str):
    from torch import nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
    if name not in table:
        raise ValueError(f"actor.activation is {name!r}; allowed for the SB3 side: {', '.join(table)}.")
    return table[name]


def build_sb3(algo: str, hp: dict[str, Any], venv, seed: int):
    """SB3's PPO or DDPG with our numbers: same networks, batch, lr, betas, gamma, clip, epochs, n_steps."""
    import numpy as np
    from stable_baselines3 import DDPG, PPO
    from stable_baselines3.common.noise import (
        NormalActionNoise,
        OrnsteinUhlenbeckActionNoise,
        VectorizedActionNoise,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    act = _activation(hp["activation"])
    if algo == "ppo":

        class TanhMeanPolicy(ActorCriticPolicy):
            """SB3's MlpPolicy with a tanh on the Gaussian mean, as our actor's last_activation: tanh."""

            def _build(self, lr_schedule) -> None:
                super()._build(lr_schedule)
                # the optimizer holds the Linear's parameters already; wrapping it adds none
                self.action_net = nn.Sequential(self.action_net, nn.Tanh())

        policy_kwargs = {
            "net_arch": {"pi": hp["pi"], "vf": hp["vf"]},
            "activation_fn": act,
            "log_std_init": math.log(hp["init_std"]),
            # SB3 defaults PPO's Adam to eps=1e-5 (ours: torch's 1e-8); same Adam on both sides
            "optimizer_kwargs": {"eps": 1e-8, "betas": tuple(hp["betas"])},
        }
        return PPO(
            TanhMeanPolicy,
            venv,
            learning_rate=hp["learning_rate"],
            n_steps=hp["n_steps"],
            batch_size=hp["batch_size"],
            n_epochs=hp["n_epochs"],
            gamma=hp["gamma"],
            gae_lambda=hp["gae_lambda"],
            clip_range=hp["clip_range"],
            clip_range_vf=hp["clip_range_vf"],
            ent_coef=hp["ent_coef"],
            vf_coef=hp["vf_coef"],
            max_grad_norm=hp["max_grad_norm"],
            policy_kwargs=policy_kwargs,
            seed=seed,
            device="cpu",
            verbose=0,
        )
    noise_cfg = dict(hp["noise"])
    kind, n, dim = noise_cfg.pop("type", "gaussian"), hp["num_envs"], venv.action_space.shape[0]
    if kind == "gaussian":
        base = NormalActionNoise(np.zeros(dim), noise_cfg.get("std", 0.1) * np.ones(dim))
    else:
        base = OrnsteinUhlenbeckActionNoise(
            np.full(dim, noise_cfg.get("mu", 0.0)),
            noise_cfg.get("sigma", 0.2) * np.ones(dim),
            theta=noise_cfg.get("theta", 0.15),
            dt=noise_cfg.get("dt", 1.0),
        )
    policy_kwargs = {
        "net_arch": {"pi": hp["pi"], "qf": hp["qf"]},
        "activation_fn": act,
        "optimizer_kwargs": {"betas": tuple(hp["betas"])},
    }
    return DDPG(
        "MlpPolicy",
        venv,
        learning_rate=hp["learning_rate"],
        buffer_size=hp["buffer_size"],
        learning_starts=hp["learning_starts"],
        batch_size=hp["batch_size"],
        tau=hp["tau"],
        gamma=hp["gamma"],
        train_freq=hp["train_freq"],
        gradient_steps=hp["gradient_steps"],
        # one independent noise process per env (a bare NormalActionNoise would give all envs the same)
        action_noise=VectorizedActionNoise(base, n),
        policy_kwargs=policy_kwargs,
        seed=seed,
        device="cpu",
        verbose=0,
    )


# ----------------------------------------------------------------------------------------------------------
# Worker: one training run, timed


class Stop(Exception):
    """Ends a run from inside its training loop (budget, cap or target reached)."""


class Clock:
    """Training time (evaluation excluded), env-step counts, timestamps ("marks") and evaluations of a run."""

    def __init__(self, prof: Profile, a: argparse.Namespace, env_cfg, warmup: int):
        self.prof, self.a, self.env_cfg, self.warmup = prof, a, env_cfg, warmup
        self.env_steps = self.episodes = 0
        self.t_begin: float | None = None
        self.eval_time = 0.0
        self.eval_cpu = 0.0  # CPU seconds of evaluations inside the throughput window
        self.marks: list[tuple[float, int, int]] = []
        # (train time, env steps, CPU time) where throughput starts
        self.window: tuple[float, int, float] | None = None
        self.cpu_last = 0.0
        self.evals: list[tuple[float, int, int, float]] = []
        self.next_eval = a.eval_every  # env steps
        self.stop_reason: str | None = None

    def begin(self) -> None:
        self.t_begin = time.perf_counter()
        self.marks.append((0.0, self.env_steps, self.episodes))

    def train_time(self) -> float:
        return time.perf_counter() - self.t_begin - self.eval_time

    def mark(self) -> None:
        """A timestamp at the end of an update cycle; opens the throughput window; checks budget and cap."""
        t = self.train_time()
        self.marks.append((t, self.env_steps, self.episodes))
        # CPU seconds of this process: less sensitive than wall time to other processes on the machine
        self.cpu_last = time.process_time()
        if self.window is None and self.env_steps >= self.warmup:
            self.window = (t, self.env_steps, self.cpu_last)
            self.prof.reset()
        if self.stop_reason is None and self.env_steps >= self.a.max_env_steps:
            self.stop_reason = "budget"
        if self.stop_reason is None and t >= self.a.cap:
            self.stop_reason = "cap"

    def evaluate(self, policy_fn) -> None:
        """Success rate of the deterministic policy on the fixed evaluation episodes, clock stopped."""
        from pipeline.evaluate import metrics, rollout

        t = self.train_time()
        t0, cpu0 = time.perf_counter(), time.process_time()
        self.prof.paused = True
        try:
            r, _ = rollout(
                policy_fn(), self.env_cfg, self.a.eval_episodes, EVAL_SEED, backend=self.a.eval_backend
            )
            success = metrics(r, float(self.env_cfg.control_dt), float(self.env_cfg.goal.reach_distance))
        finally:
            self.prof.paused = False
            self.eval_time += time.perf_counter() - t0
            if self.window is not None:
                self.eval_cpu += time.process_time() - cpu0
        rate = success["eval/success_rate"]
        self.evals.append((round(t, 2), self.env_steps, self.episodes, rate))
        if self.stop_reason is None and rate >= self.a.target:
            self.stop_reason = "reached"
        self.next_eval = (self.env_steps // self.a.eval_every + 1) * self.a.eval_every

    def maybe_evaluate(self, policy_fn) -> None:
        # one schedule in env steps for both sides: an episode-based one would favour shorter episodes
        if self.a.eval_every > 0 and self.env_steps >= self.next_eval:
            self.evaluate(policy_fn)

    def result(self) -> dict[str, Any]:
        last_t, last_steps, _ = self.marks[-1]
        out: dict[str, Any] = {
            "marks": len(self.marks),
            "train_time_s": round(last_t, 2),
            "env_steps": last_steps,
            "episodes": self.episodes,
            "stop": self.stop_reason,
            "evals": self.evals,
            "eval_time_s": round(self.eval_time, 2),
        }
        if self.window is not None and last_t > self.window[0]:
            wall, steps = last_t - self.window[0], last_steps - self.window[1]
            cpu = self.cpu_last - self.window[2] - self.eval_cpu
            out.update(
                steps_per_s=steps / wall,
                steps_per_cpu_s=steps / cpu,
                window_s=round(wall, 2),
                window_env_steps=steps,
                profile=self.prof.shares(wall, CATEGORIES),
            )
        reached = next((e for e in self.evals if e[3] >= self.a.target), None)
        out["reached"] = (
            None
            if reached is None
            else {"t": reached[0], "env_steps": reached[1], "episodes": reached[2], "success": reached[3]}
        )
        return out


def instrument(prof: Profile, clock: Clock, table: list[tuple[str, str | None, str, str]]) -> list[str]:
    """Wrap the profiled methods; count training env steps and episodes at our engine's step."""
    from envs.nav_env import NavVecEnv

    step = NavVecEnv.step

    def counted_step(self, actions):
        out = step(self, actions)
        if not prof.paused:
            clock.env_steps += self.num_envs
            clock.episodes += int(out[2].sum())
        return out

    prof.patch(NavVecEnv, "step", counted_step)
    missing = []
    for module, owner, attr, category in [*table, *PROFILE_TORCH]:
        mod = importlib.import_module(module)
        target = getattr(mod, owner) if owner else mod
        if not prof.wrap(target, attr, category):
            missing.append(f"{module}.{owner or ''}.{attr}")
    return missing


def train_ours(a: argparse.Namespace) -> dict[str, Any]:
    """pipeline.train.run on our batched engine, stopped from inside its loop by budget, cap or target."""
    from pipeline import train

    tmp = Path(tempfile.mkdtemp(prefix="bench-ours-"))
    # one MLflow store for all runs of a benchmark invocation (as a user's project has one)
    store = a.store or tmp / "mlflow.db"
    cfg = compose_cfg(
        a.algo,
        [
            f"shaping={a.shaping}",
            f"seed={a.seed}",
            f"train.num_envs={a.num_envs}",
            "train.episodes=1000000000",
            "train.progress=false",
            "train.torch_threads=1",
            f"artifacts_dir={tmp}",
            f"tracking.uri=sqlite:///{store}",
            *a.override,
        ],
    )
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=int(cfg.algo.get("num_warmup_steps", 0)))
    missing = instrument(prof, clock, PROFILE_OURS)
    # our trainers hand control back once per update cycle (PPO: an iteration; DDPG: a chunk of vector steps)
    for trainer in train.TRAINERS.values():
        advance = trainer.advance

        def timed_advance(self, advance=advance):
            if clock.t_begin is None:
                clock.begin()
            if clock.stop_reason:
                raise Stop(clock.stop_reason)
            advance(self)
            clock.mark()
            clock.maybe_evaluate(self.policy)  # the same policy() the train loop hands to on_checkpoint

        prof.patch(trainer, "advance", timed_advance)

    startup = None
    try:
        t0 = time.perf_counter()
        train.run(cfg)  # checkpoints and MLflow logging as in any run (train.checkpoint_every episodes)
    except Stop:
        pass
    finally:
        startup = (clock.t_begin or t0) - _T_PROCESS
        prof.restore()
        shutil.rmtree(tmp, ignore_errors=True)
    return {**clock.result(), "startup_s": round(startup, 2), "not_instrumented": missing}


def train_sb3(a: argparse.Namespace) -> dict[str, Any]:
    """SB3 PPO or DDPG over a DummyVecEnv of our gym envs, stopped by a callback at budget, cap or target."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    import envs  # noqa: F401  (registers the gym id)

    cfg = compose_cfg(a.algo, [f"train.num_envs={a.num_envs}", *a.override])
    hp = shared_hparams(cfg)
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=hp.get("learning_starts", 0))
    missing = instrument(prof, clock, PROFILE_SB3)
    env_cfg = dict(__import__("omegaconf").OmegaConf.to_container(cfg.env, resolve=True))
    venv = make_vec_env(
        ENV_ID,
        n_envs=a.num_envs,
        seed=a.seed,
        vec_env_cls=DummyVecEnv,
        env_kwargs={"cfg": env_cfg, "backend": a.gym_backend},
    )
    model = build_sb3(a.algo, hp, venv, a.seed)
    on_policy = a.algo == "ppo"
    chunk = int(cfg.train.ddpg_chunk_steps)  # timestamps as often as our DDPG trainer hands back control

    class Deterministic(torch.nn.Module):
        """obs [N, 26] -> SB3's deterministic actions, for pipeline.evaluate.rollout."""

        def __init__(self, policy):
            super().__init__()
            self.policy = policy

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.policy._predict(obs, deterministic=True)

    policy_fn = lambda: Deterministic(model.policy)

    class BenchCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.vector_steps = 0

        def _on_training_start(self) -> None:
            clock.begin()

        def _on_rollout_start(self) -> None:
            # on-policy: a rollout starts right after the previous update, where ours hands back control
            if on_policy and self.vector_steps > 0:
                clock.mark()
                clock.maybe_evaluate(policy_fn)

        def _on_step(self) -> bool:
            self.vector_steps += 1
            if not on_policy and self.vector_steps % chunk == 0:
                clock.mark()
                clock.maybe_evaluate(policy_fn)
            return clock.stop_reason is None

    try:
        model.learn(total_timesteps=10**12, callback=BenchCallback())
    finally:
        prof.restore()
        venv.close()
    startup = clock.t_begin - _T_PROCESS
    return {**clock.result(), "startup_s": round(startup, 2), "not_instrumented": missing}


# ----------------------------------------------------------------------------------------------------------
# Parent: interleaved runs and the tables


def worker_argv(a: argparse.Namespace, side: str, algo: str, seed: int, phase: str, store: Path) -> list[str]:
    budget = a.ppo_steps if algo == "ppo" else a.ddpg_steps
    cap = (a.ppo_cap if algo == "ppo" else a.ddpg_cap) if phase == "solve" else a.throughput_cap
    argv = [
        __file__,
        "--worker",
        side,
        "--algo",
        algo,
        "--seed",
        str(seed),
        "--num-envs",
        str(a.num_envs),
        "--shaping",
        a.shaping,
        "--gym-backend",
        a.gym_backend,
        "--cap",
        str(cap),
        "--max-env-steps",
        str(budget if phase == "throughput" else 10**12),
        "--eval-every",
        str(a.eval_every if phase == "solve" else 0),
        "--eval-episodes",
        str(a.eval_episodes),
        "--eval-backend",
        a.eval_backend,
        "--target",
        str(a.target),
        "--store",
        str(store),
    ]
    for o in a.override:
        argv += ["--override", o]
    return argv


def run_phase(
    a: argparse.Namespace, phase: str, repeats: dict[str, int], store: Path
) -> dict[str, list[tuple[dict, dict]]]:
    """Pairs (ours, SB3) per algo, interleaved: ours s0, SB3 s0, ours s1, SB3 s1, ..."""
    pairs: dict[str, list[tuple[dict, dict]]] = {}
    for algo in a.algos:
        for seed in range(repeats[algo]):
            pair = []
            for side in ("ours", "sb3"):
                cap = (a.ppo_cap if algo == "ppo" else a.ddpg_cap) if phase == "solve" else a.throughput_cap
                out = run_worker(
                    worker_argv(a, side, algo, seed, phase, store),
                    timeout=cap + 300,
                    inprocess=main if a.inprocess else None,
                )
                out.update(side=side, algo=algo, seed=seed)
                pair.append(out)
                print(
                    f"  {phase:10s} {algo:4s} {side:4s} seed {seed}: "
                    + (
                        out["error"]
                        if "error" in out
                        else f"{out.get('steps_per_s', float('nan')):,.0f} env-steps/s, "
                        f"{out['env_steps']:,} env steps in {out['train_time_s']:.0f} s, stop={out['stop']}, "
                        f"reached={out['reached']}"
                    ),
                    file=sys.stderr,
                )
            pairs.setdefault(algo, []).append((pair[0], pair[1]))
    return pairs


def _ok(r: dict, key: str = "steps_per_s") -> bool:
    return "error" not in r and r.get(key) is not None


def hparam_table(a: argparse.Namespace) -> str:
    """Both sides' settings, from the same config."""
    rows = []
    for algo in a.algos:
        hp = shared_hparams(compose_cfg(algo, [f"train.num_envs={a.num_envs}", *a.override]))
        if algo == "ppo":
            rows += [
                ["PPO", "envs", f"train.num_envs={hp['num_envs']}", f"DummyVecEnv of {hp['num_envs']}"],
                [
                    "PPO",
                    "rollout per env",
                    f"num_steps_per_env={hp['n_steps'] + 1} (last is look-ahead)",
                    f"n_steps={hp['n_steps']}",
                ],
                [
                    "PPO",
                    "mini-batch",
                    f"{hp['num_envs'] * hp['n_steps']} / num_mini_batches = {hp['batch_size']}",
                    f"batch_size={hp['batch_size']}",
                ],
                [
                    "PPO",
                    "epochs, lr, Adam betas",
                    f"{hp['n_epochs']}, {hp['learning_rate']:g}, {hp['betas']}",
                    f"n_epochs={hp['n_epochs']}, learning_rate={hp['learning_rate']:g}, betas, eps=1e-8",
                ],
                [
                    "PPO",
                    "gamma, lambda, clip",
                    f"{hp['gamma']}, {hp['gae_lambda']}, {hp['clip_range']}",
                    f"gamma, gae_lambda, clip_range, clip_range_vf={hp['clip_range_vf']}",
                ],
                [
                    "PPO",
                    "entropy, value coef, grad norm",
                    f"{hp['ent_coef']}, {hp['vf_coef']}, {hp['max_grad_norm']}",
                    "ent_coef, vf_coef, max_grad_norm (same)",
                ],
                [
                    "PPO",
                    "networks",
                    (
                        f"actor 26-{'-'.join(map(str, hp['pi']))}-2 {hp['activation']} (tanh mean), "
                        f"critic 26-{'-'.join(map(str, hp['vf']))}-1, std {hp['init_std']}"
                    ),
                    "net_arch pi/vf the same, activation_fn, tanh on the mean (TanhMeanPolicy), log_std_init",
                ],
                [
                    "PPO",
                    "left at each library's default",
                    (
                        "rsl_rl init; advantages normalised per rollout; "
                        "value clip as max(unclipped, clipped) loss"
                    ),
                    "orthogonal init; advantages normalised per mini-batch; clipped value loss",
                ],
            ]
        else:
            rows += [
                ["DDPG", "envs", f"train.num_envs={hp['num_envs']}", f"DummyVecEnv of {hp['num_envs']}"],
                [
                    "DDPG",
                    "batch, lr, Adam betas",
                    f"{hp['batch_size']}, {hp['learning_rate']:g}, {hp['betas']}",
                    "batch_size, learning_rate, betas (same)",
                ],
                [
                    "DDPG",
                    "gamma, tau, buffer",
                    f"{hp['gamma']}, {hp['tau']}, {hp['buffer_size']:,}",
                    "gamma, tau, buffer_size (same)",
                ],
                [
                    "DDPG",
                    "warm-up (uniform random)",
                    f"num_warmup_steps={hp['learning_starts']} env steps",
                    f"learning_starts={hp['learning_starts']}",
                ],
                [
                    "DDPG",
                    "updates",
                    f"updates_per_step={hp['gradient_steps']} per vector step",
                    f"train_freq=1 (vector step), gradient_steps={hp['gradient_steps']}",
                ],
                [
                    "DDPG",
                    "exploration noise",
                    f"{hp['noise']}",
                    "VectorizedActionNoise(NormalActionNoise) per env",
                ],
                [
                    "DDPG",
                    "networks",
                    (
                        f"actor 26-{'-'.join(map(str, hp['pi']))}-2 {hp['activation']} + tanh, "
                        f"critic 28-{'-'.join(map(str, hp['qf']))}-1"
                    ),
                    "net_arch pi/qf the same, activation_fn",
                ],
            ]
    rows += [
        [
            "both",
            "shaping / reward",
            f"shaping={a.shaping}, reward=progress",
            "reward=progress (same env cfg)",
        ],
        [
            "both",
            "engine",
            "batched (16 envs in one VecEnv)",
            f"gym wrapper, backend={a.gym_backend}, one per copy",
        ],
        ["both", "threads", "torch 1 thread, OMP/MKL 1", "torch 1 thread, OMP/MKL 1"],
    ]
    return markdown_table(["algo", "setting", "ours (conf/algo)", "SB3"], rows, "llll")


def throughput_tables(a: argparse.Namespace, pairs: dict[str, list[tuple[dict, dict]]]) -> tuple[str, str]:
    rows, prof_rows = [], []
    for algo, ps in pairs.items():
        ok = [(o, s) for o, s in ps if _ok(o) and _ok(s)]
        ratios = [o["steps_per_s"] / s["steps_per_s"] for o, s in ok]
        med = median(ratios)
        verdict = "–" if med is None else ("met" if med >= TARGETS[algo] else "missed")
        errs = [r["error"] for p in ps for r in p if "error" in r]
        rows.append(
            [
                algo.upper(),
                spread((o["steps_per_s"] for o, _ in ps if _ok(o)), ",.0f"),
                spread((s["steps_per_s"] for _, s in ps if _ok(s)), ",.0f"),
                spread(ratios),
                spread(o["steps_per_cpu_s"] / s["steps_per_cpu_s"] for o, s in ok),
                f"≥ {TARGETS[algo]:g}×",
                verdict + (f" ({len(errs)} failed: {errs[0]})" if errs else ""),
                f"{median(o['peak_rss_mb'] for o, _ in ps if 'peak_rss_mb' in o) or 0:,.0f}",
                f"{median(s['peak_rss_mb'] for _, s in ps if 'peak_rss_mb' in s) or 0:,.0f}",
                (
                    f"{median(o.get('window_env_steps') for o, _ in ps) or 0:,.0f} / "
                    f"{median(s.get('window_env_steps') for _, s in ps) or 0:,.0f}"
                ),
            ]
        )
        for side, idx in (("ours", 0), ("SB3", 1)):
            runs = [p[idx] for p in ps if _ok(p[idx])]
            if not runs:
                continue
            shares = {
                c: median(r["profile"][c] / r["window_s"] for r in runs) for c in (*CATEGORIES, "other")
            }
            per_step = {
                c: median(r["profile"][c] / r["window_env_steps"] * 1e6 for r in runs)
                for c in (*CATEGORIES, "other")
            }
            prof_rows.append(
                [
                    f"{algo.upper()} {side}",
                    *(f"{shares[c]:.0%} ({per_step[c]:.0f})" for c in (*CATEGORIES, "other")),
                    f"{1e6 / median(r['steps_per_s'] for r in runs):.0f}",
                ]
            )
    table = markdown_table(
        [
            "algo",
            "ours env-steps/s",
            "SB3 env-steps/s",
            "ours / SB3 per pair",
            "same, per CPU-second",
            "target",
            "verdict",
            "ours peak RSS MB",
            "SB3 peak RSS MB",
            "window env steps (ours / SB3)",
        ],
        rows,
    )
    prof = markdown_table(["run", *CATEGORIES, "other", "µs per env step"], prof_rows)
    return table, prof


def solve_table(a: argparse.Namespace, pairs: dict[str, list[tuple[dict, dict]]]) -> str:
    def cell(r: dict, cap: float) -> str:
        if "error" in r:
            return f"failed: {r['error']}"
        if r["reached"]:
            x = r["reached"]
            return f"{x['t']:.0f} s ({x['env_steps']:,} steps, {x['episodes']} ep., {x['success']:.0%})"
        best = max((e[3] for e in r["evals"]), default=float("nan"))
        return f"not reached in {cap:.0f} s (best {best:.0%}, {r['env_steps']:,} steps)"

    rows = []
    for algo, ps in pairs.items():
        cap = a.ppo_cap if algo == "ppo" else a.ddpg_cap
        for o, s in ps:
            if "error" not in o and "error" not in s and o["reached"] and s["reached"]:
                ratio = f"{s['reached']['t'] / o['reached']['t']:.2f}"
            elif "error" not in o and "error" not in s and o["reached"]:
                ratio = f"> {cap / o['reached']['t']:.2f}"
            else:
                ratio = "–"
            rows.append(
                [
                    algo.upper(),
                    o["seed"],
                    cell(o, cap),
                    cell(s, cap),
                    ratio,
                    f"{o.get('startup_s', float('nan')):.1f} / {s.get('startup_s', float('nan')):.1f}",
                    f"{o.get('peak_rss_mb', 0):,.0f} / {s.get('peak_rss_mb', 0):,.0f}",
                ]
            )
    return markdown_table(
        [
            "algo",
            "seed",
            f"ours: time to {a.target:.0%}",
            f"SB3: time to {a.target:.0%}",
            "SB3 / ours time",
            "start-up s (ours / SB3)",
            "peak RSS MB (ours / SB3)",
        ],
        rows,
    )


THROUGHPUT_NOTE = (
    "env-steps/s over the window after the first update cycle (PPO: after iteration 1; DDPG: after the "
    "random warm-up), up to a budget of {ppo:,} (PPO) / {ddpg:,} (DDPG) env steps; no evaluation. "
    "Cells: median (min–max); the ratio is taken within each pair (the verdict reads it); per CPU-second "
    "divides by each worker's own CPU time instead, which other processes on the machine disturb less. "
    "Peak RSS: the worker process (median over the runs)."
)
PROFILE_NOTE = (
    "Where the time goes (same window, median share of wall time, µs per env step in brackets): env = the "
    "engine step (SB3: DummyVecEnv.step_wait with the gym wrappers), act = policy forward and storing "
    "transitions, learn = the update's forward, loss and bookkeeping (GAE included), backward = "
    "`Tensor.backward`, optimizer = `Adam.step`, logging = episode recorder / Monitor, MLflow metrics and "
    "checkpoints / SB3 logger, other = the rest of the loop."
)
SOLVE_NOTE = (
    "Training wall time (evaluation excluded; start-up excluded and shown apart) until the first evaluation "
    "at ≥ {target:.0%}: `pipeline.evaluate.rollout` of the deterministic policy, {episodes} single-goal "
    "episodes on the {backend} engine, seed {seed} for every evaluation of both sides, every {every:,} "
    "training env steps (checked once per update cycle). Caps: PPO {ppo_cap:.0f} s, DDPG {ddpg_cap:.0f} s "
    'of training per run; "not reached in T" is what it says.'
)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", nargs="+", default=["ppo", "ddpg"], choices=["ppo", "ddpg"])
    ap.add_argument("--repeats", type=int, default=3, help="throughput pairs per algo")
    ap.add_argument(
        "--solve-repeats",
        type=int,
        nargs=2,
        default=[3, 1],
        metavar=("PPO", "DDPG"),
        help="time-to-solve pairs for PPO and DDPG (0 0: skip); SB3 DDPG may take its whole cap",
    )
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument(
        "--ppo-steps", type=int, default=16384, help="throughput budget: 4 PPO iterations of 16 envs"
    )
    ap.add_argument("--ddpg-steps", type=int, default=16384, help="throughput budget in env steps")
    ap.add_argument(
        "--throughput-cap", type=float, default=120.0, help="wall-clock cap of a throughput run, s"
    )
    ap.add_argument("--ppo-cap", type=float, default=300.0, help="time-to-solve cap per PPO run, s")
    ap.add_argument("--ddpg-cap", type=float, default=480.0, help="time-to-solve cap per DDPG run, s")
    ap.add_argument("--target", type=float, default=0.8, help="evaluated success rate to reach")
    ap.add_argument("--eval-every", type=int, default=8192, help="training env steps between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--eval-backend", default="batched", help="engine of the evaluations (both sides)")
    ap.add_argument("--shaping", default="none", help="our shaping (SB3 has none)")
    ap.add_argument("--gym-backend", default="batched", help="engine inside SB3's gym envs")
    ap.add_argument(
        "--override", action="append", default=[], help="extra Hydra override for both sides' config"
    )
    ap.add_argument("--quick", action="store_true", help="1 pair per algo and phase, caps 90 / 120 s")
    ap.add_argument("--json", type=Path, help="also write every run's raw result here")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument("--inprocess", action="store_true", help="run the workers in this process (smoke tests)")
    ap.add_argument("--worker", choices=["ours", "sb3"], help=argparse.SUPPRESS)
    ap.add_argument("--store", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--algo", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--cap", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--max-env-steps", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        pin_threads()
        emit((train_ours if a.worker == "ours" else train_sb3)(a))
        return
    if importlib.util.find_spec("stable_baselines3") is None:
        raise SystemExit(
            "error: stable-baselines3 is not installed; allowed: install the bench extra "
            "(pip install -e '.[bench]') to compare against it."
        )
    if a.quick:
        a.repeats, a.solve_repeats, a.ppo_cap, a.ddpg_cap = 1, [1, 1], 90.0, 120.0

    t0 = time.perf_counter()
    # one MLflow store for all our runs of this invocation, as a user's project has one
    store_dir = Path(tempfile.mkdtemp(prefix="bench-mlflow-"))
    try:
        through = run_phase(a, "throughput", {"ppo": a.repeats, "ddpg": a.repeats}, store_dir / "mlflow.db")
        solve_repeats = dict(zip(("ppo", "ddpg"), a.solve_repeats))
        solve = run_phase(a, "solve", solve_repeats, store_dir / "mlflow.db") if any(a.solve_repeats) else {}
    finally:
        shutil.rmtree(store_dir, ignore_errors=True)
    table, prof = throughput_tables(a, through)
    body = [
        "## 2. Training: our PPO / DDPG vs Stable-Baselines3 on the same world",
        "",
        f"Command: `{command_line()}` ({time.perf_counter() - t0:.0f} s)  ",
        f"Machine: {machine_line()}.",
        "",
        (
            "Same hyper-parameters on both sides (read from conf/algo/*.yaml and mapped onto SB3's "
            "arguments); nothing tuned for either:"
        ),
        "",
        hparam_table(a),
        "",
        f"### Throughput ({a.repeats} interleaved pair(s) per algo, seeds 0..{a.repeats - 1})",
        "",
        THROUGHPUT_NOTE.format(ppo=a.ppo_steps, ddpg=a.ddpg_steps),
        "",
        table,
        "",
        PROFILE_NOTE,
        "",
        prof,
        "",
    ]
    if solve:
        body += [
            (
                f"### Time to {a.target:.0%} evaluated success "
                f"({a.solve_repeats[0]} PPO, {a.solve_repeats[1]} DDPG interleaved pair(s))"
            ),
            "",
            SOLVE_NOTE.format(
                target=a.target,
                episodes=a.eval_episodes,
                backend=a.eval_backend,
                seed=EVAL_SEED,
                every=a.eval_every,
                ppo_cap=a.ppo_cap,
                ddpg_cap=a.ddpg_cap,
            ),
            "",
            solve_table(a, solve),
            "",
        ]
    text = "\n".join(body)
    print(text)
    if a.json:
        a.json.write_text(json.dumps({"throughput": through, "solve": solve}, indent=1))
    if not a.no_write:
        write_section("train", text, a.report)


if __name__ == "__main__":
    main()
