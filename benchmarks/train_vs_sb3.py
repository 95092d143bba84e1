"""Training throughput and time-to-solve: our PPO / DDPG / TD3 / SAC (pipeline.train) vs Stable-Baselines3's
on the same world through our SB3 VecEnv adapter (envs/sb3.py), A/B interleaved, each run in its own subprocess.

    python benchmarks/train_vs_sb3.py [--quick] [--algos ppo ddpg td3 sac | all] [--repeats 3]
        [--solve-repeats [ALGO=]N ...] [--steps [ALGO=]N ...] [--cap [ALGO=]SECONDS ...]
        [--target 0.8] [--json out.json]

Per-algorithm settings take `ALGO=VALUE` (that algo) or a bare `VALUE` (every algo); the defaults are each
algo's row of ALGOS (budget 16,384 env steps; caps PPO 300 s, others 480 s; solve pairs PPO 3, others 1;
`--quick`: one pair, caps PPO 90 s, others 120 s). Explicit values win over `--quick`'s. The default
`--algos` are PPO and DDPG (TD3 and SAC each add 3 throughput pairs and a time-to-solve pair of up to
2 x 480 s); `--algos all` runs every row.

Two phases, each interleaved ours, SB3, ours, SB3, ... with seeds 0, 1, 2, ... (pair i: both sides seed i):
1. throughput: a fixed env-step budget, no evaluation. env-steps/s is taken over a window that skips the
   first update cycle (on-policy: one rollout + update; off-policy: the random warm-up), from timestamps
   the worker takes at the same point of each side's loop (after each on-policy update; every
   train.off_policy_chunk_steps = 64 off-policy vector steps, where our trainer hands back control). A
   profile of the same window splits the wall time into env, act, learn, backward, optimizer, logging and
   other, by timers wrapped around the libraries' own methods (exclusive: a nested timer is taken out of
   its parent).
2. time-to-solve: train until the deterministic policy's success rate, evaluated every `--eval-every` env
   steps (checked at those same timestamps) with `pipeline.evaluate.rollout` on the same seed and episodes
   for both sides, reaches `--target`, or until the side's wall-clock cap. The clock stops while
   evaluating; the time reported is training time from the first update cycle's start (start-up is its
   own column).

Whether an algorithm is on- or off-policy is read from our config (the runner conf/algo/<algo>.yaml names)
and must agree with its SB3 class. Hyper-parameters come from our composed config (conf/algo/*.yaml) and
are mapped onto SB3's arguments, so both sides train with the same numbers; the table written next to the
results lists both, and what SB3 cannot match exactly. Ours trains with `shaping=none` (SB3 has no
Lyapunov shaping) on its batched engine; SB3 steps the same 16 envs on the same engine through its VecEnv
adapter (`envs.sb3.Sb3NavVecEnv(envs.make(cfg, 16, "batched"))`, its fastest path: one batched step, SB3's
numpy arrays and infos). Writes the section "train" of reports/benchmarks.md.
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import (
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


def eval_seed() -> int:
    """The evaluate stage's first seed of its origin episodes (conf/config.yaml): a range no training run uses."""
    from pipeline import params

    return int(params.config([]).evaluate.starts.origin.seed_offset)


# Where each side's time goes: (module, class or None for a module attribute, method, category).
# Ours: these rows, plus the methods below of the algorithm class conf/algo/<algo>.yaml names.
PROFILE_OURS = [
    ("envs.nav_env", "NavVecEnv", "step", "env"),
    ("pipeline.recorder", "EpisodeRecorder", "step", "logging"),
    ("pipeline.tracking", "Tracker", "metrics", "logging"),
    ("pipeline.tracking", "Tracker", "flush", "logging"),
    ("pipeline.checkpoint", None, "write", "logging"),
    ("pipeline.runners.holdback", "HoldBack", "push", "act"),  # the runners' shaping layer
]
# methods of our algorithm class (algorithm.class_name) per loop kind: on-policy (True) / off-policy (False)
ALGORITHM_METHODS = {
    True: [("act", "act"), ("process_env_step", "act"), ("compute_returns", "learn"), ("update", "learn")],
    False: [("act", "act"), ("act_random", "act"), ("store", "act"), ("update", "learn")],
}
# SB3: these rows, the loop kind's rows below, and the SB3 class's own `train` (learn)
PROFILE_SB3 = [
    ("envs.nav_env", "NavVecEnv", "step", "env"),
    # the adapter's own share: numpy arrays, SB3's infos and Monitor's episode records
    ("envs.sb3", "Sb3NavVecEnv", "step_wait", "env"),
    ("stable_baselines3.common.logger", "Logger", "record", "logging"),
    ("stable_baselines3.common.logger", "Logger", "dump", "logging"),
    ("stable_baselines3.common.base_class", "BaseAlgorithm", "_update_info_buffer", "logging"),
]
PROFILE_SB3_LOOP = {
    True: [
        ("stable_baselines3.common.policies", "ActorCriticPolicy", "forward", "act"),
        ("stable_baselines3.common.buffers", "RolloutBuffer", "add", "act"),
        ("stable_baselines3.common.buffers", "RolloutBuffer", "compute_returns_and_advantage", "learn"),
    ],
    False: [
        ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_sample_action", "act"),
        ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_store_transition", "act"),
    ],
}
PROFILE_TORCH = [("torch", "Tensor", "backward", "backward"), ("torch.optim", "Adam", "step", "optimizer")]


# ----------------------------------------------------------------------------------------------------------
# Shared configuration


def compose_cfg(algo: str, overrides: list[str]):
    """Our composed config for `algo` (plus e.g. experiment=smoke), as pipeline.train reads it."""
    from pipeline import params

    return params.config([f"algo={algo}", *overrides])


def on_policy(cfg) -> bool:
    """Whether our trainer for `cfg` is on-policy: read from the runner conf/algo/<algo>.yaml names."""
    from pipeline.runners.off_policy_runner import OffPolicyRunner  # imported with pipeline.train
    from pipeline.train import runner_class

    runner = runner_class(cfg)
    if issubclass(runner, OffPolicyRunner):
        return False
    from pipeline.runners.on_policy import OnPolicyRunner  # imported only where it may be the runner

    if issubclass(runner, OnPolicyRunner):
        return True
    raise SystemExit(
        f"error: conf/algo/{cfg.algo.name}.yaml names the runner {runner.__module__}:{runner.__qualname__}; "
        "allowed here: a subclass of pipeline.runners.on_policy:OnPolicyRunner or "
        "pipeline.runners.off_policy_runner:OffPolicyRunner (the two loops this benchmark times)."
    )


def sb3_on_policy(sb3_name: str) -> bool:
    """Whether SB3's class `sb3_name` is on-policy (an OnPolicyAlgorithm) or off-policy."""
    import stable_baselines3
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    cls = getattr(stable_baselines3, sb3_name)
    if issubclass(cls, OnPolicyAlgorithm):
        return True
    if issubclass(cls, OffPolicyAlgorithm):
        return False
    raise SystemExit(f"error: stable_baselines3.{sb3_name} is neither on- nor off-policy.")


def _mlp(hidden: list[int]) -> str:
    return "-".join(map(str, hidden))


# --- PPO ---------------------------------------------------------------------------------------------------


def ppo_hparams(cfg) -> dict[str, Any]:
    """PPO's numbers, from conf/algo/ppo.yaml and train.num_envs."""
    a, n = cfg.algo, int(cfg.train.num_envs)
    alg = a.algorithm
    from pipeline.runners.on_policy import OnPolicyRunner

    steps = int(a.num_steps_per_env) - 1  # ours: the last env step of a rollout is look-ahead only
    # the runner's own rule (algo.mini_batch_size sets num_mini_batches), read from the runner's train cfg
    mini = int(OnPolicyRunner.train_cfg(a, cfg.shaping, n).cfg["algorithm"]["num_mini_batches"])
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


def ppo_sb3(hp: dict[str, Any], venv) -> tuple[Any, dict[str, Any]]:
    """SB3 PPO with our numbers: same networks, batch, lr, betas, gamma, clip, epochs, n_steps."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class TanhMeanPolicy(ActorCriticPolicy):
        """SB3's MlpPolicy with a tanh on the Gaussian mean, as our actor's last_activation: tanh."""

        def _build(self, lr_schedule) -> None:
            super()._build(lr_schedule)
            # the optimizer holds the Linear's parameters already; wrapping it adds none
            self.action_net = nn.Sequential(self.action_net, nn.Tanh())

    policy_kwargs = {
        "net_arch": {"pi": hp["pi"], "vf": hp["vf"]},
        "activation_fn": _activation(hp["activation"]),
        "log_std_init": math.log(hp["init_std"]),
        # SB3 defaults PPO's Adam to eps=1e-5 (ours: torch's 1e-8); same Adam on both sides
        "optimizer_kwargs": {"eps": 1e-8, "betas": tuple(hp["betas"])},
    }
    return TanhMeanPolicy, {
        "learning_rate": hp["learning_rate"],
        "n_steps": hp["n_steps"],
        "batch_size": hp["batch_size"],
        "n_epochs": hp["n_epochs"],
        "gamma": hp["gamma"],
        "gae_lambda": hp["gae_lambda"],
        "clip_range": hp["clip_range"],
        "clip_range_vf": hp["clip_range_vf"],
        "ent_coef": hp["ent_coef"],
        "vf_coef": hp["vf_coef"],
        "max_grad_norm": hp["max_grad_norm"],
        "policy_kwargs": policy_kwargs,
    }


def ppo_settings(hp: dict[str, Any]) -> list[list[str]]:
    return [
        ["envs", f"train.num_envs={hp['num_envs']}", f"Sb3NavVecEnv of {hp['num_envs']}"],
        [
            "rollout per env",
            f"num_steps_per_env={hp['n_steps'] + 1} (last is look-ahead)",
            f"n_steps={hp['n_steps']}",
        ],
        [
            "mini-batch",
            f"{hp['num_envs'] * hp['n_steps']} / num_mini_batches = {hp['batch_size']}",
            f"batch_size={hp['batch_size']}",
        ],
        [
            "epochs, lr, Adam betas",
            f"{hp['n_epochs']}, {hp['learning_rate']:g}, {hp['betas']}",
            f"n_epochs={hp['n_epochs']}, learning_rate={hp['learning_rate']:g}, betas, eps=1e-8",
        ],
        [
            "gamma, lambda, clip",
            f"{hp['gamma']}, {hp['gae_lambda']}, {hp['clip_range']}",
            f"gamma, gae_lambda, clip_range, clip_range_vf={hp['clip_range_vf']}",
        ],
        [
            "entropy, value coef, grad norm",
            f"{hp['ent_coef']}, {hp['vf_coef']}, {hp['max_grad_norm']}",
            "ent_coef, vf_coef, max_grad_norm (same)",
        ],
        [
            "networks",
            (
                f"actor 26-{_mlp(hp['pi'])}-2 {hp['activation']} (tanh mean), "
                f"critic 26-{_mlp(hp['vf'])}-1, std {hp['init_std']}"
            ),
            "net_arch pi/vf the same, activation_fn, tanh on the mean (TanhMeanPolicy), log_std_init",
        ],
        [
            "left at each library's default",
            "rsl_rl init; advantages normalised per rollout; value clip as max(unclipped, clipped) loss",
            "orthogonal init; advantages normalised per mini-batch; clipped value loss",
        ],
    ]


# --- off-policy: DDPG, TD3, SAC -----------------------------------------------------------------------------


def off_policy_hparams(cfg) -> dict[str, Any]:
    """What DDPG, TD3 and SAC share (conf/algo/<algo>.yaml and train.num_envs); each adds its own."""
    a, n = cfg.algo, int(cfg.train.num_envs)
    alg = a.algorithm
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
        "pi": list(a.actor.hidden_dims),
        "qf": list(a.critic.hidden_dims),
        "activation": a.actor.activation,
    }


def ddpg_hparams(cfg) -> dict[str, Any]:
    return {**off_policy_hparams(cfg), "noise": dict(cfg.algo.algorithm.noise)}


def td3_hparams(cfg) -> dict[str, Any]:
    alg = cfg.algo.algorithm
    return {
        **ddpg_hparams(cfg),
        "policy_delay": int(alg.policy_delay),
        # ours: in units of the action scale; SB3: in its [-1, 1] action space; our actions are in [-1, 1]
        "target_policy_noise": float(alg.target_noise),
        "target_noise_clip": float(alg.noise_clip),
    }


def sac_hparams(cfg) -> dict[str, Any]:
    alg = cfg.algo.algorithm
    target = alg.get("target_entropy")
    return {
        **off_policy_hparams(cfg),
        "init_alpha": float(alg.init_alpha),
        "target_entropy": None if target is None else float(target),  # None: -(number of actions), both sides
    }


def _off_policy_sb3(hp: dict[str, Any], n_critics: int | None = None) -> dict[str, Any]:
    """SB3 arguments DDPG, TD3 and SAC share: replay, warm-up, updates per vector step, networks, Adam."""
    policy_kwargs: dict[str, Any] = {
        "net_arch": {"pi": hp["pi"], "qf": hp["qf"]},
        "activation_fn": _activation(hp["activation"]),
        # actor and critic Adam (SB3's off-policy Adam keeps torch's eps=1e-8, as ours)
        "optimizer_kwargs": {"betas": tuple(hp["betas"])},
    }
    if n_critics is not None:
        policy_kwargs["n_critics"] = n_critics
    return {
        "learning_rate": hp["learning_rate"],
        "buffer_size": hp["buffer_size"],
        "learning_starts": hp["learning_starts"],
        "batch_size": hp["batch_size"],
        "tau": hp["tau"],
        "gamma": hp["gamma"],
        # train_freq=1 is one vector step of all envs, as our updates_per_step
        "train_freq": hp["train_freq"],
        "gradient_steps": hp["gradient_steps"],
        "policy_kwargs": policy_kwargs,
    }


def _action_noise(hp: dict[str, Any], venv):
    """Our exploration noise config as SB3's: one independent process per env."""
    import numpy as np
    from stable_baselines3.common.noise import (
        NormalActionNoise,
        OrnsteinUhlenbeckActionNoise,
        VectorizedActionNoise,
    )

    noise_cfg = dict(hp["noise"])
    kind, n, dim = noise_cfg.pop("type", "gaussian"), hp["num_envs"], venv.action_space.shape[0]
    if kind == "gaussian":
        base = NormalActionNoise(np.zeros(dim), noise_cfg.get("std", 0.1) * np.ones(dim))
    elif kind == "ou":
        base = OrnsteinUhlenbeckActionNoise(
            np.full(dim, noise_cfg.get("mu", 0.0)),
            noise_cfg.get("sigma", 0.2) * np.ones(dim),
            theta=noise_cfg.get("theta", 0.15),
            dt=noise_cfg.get("dt", 1.0),
        )
    else:
        raise ValueError(f"algorithm.noise.type is {kind!r}; allowed for the SB3 side: gaussian, ou.")
    # a bare NormalActionNoise would give all envs the same noise
    return VectorizedActionNoise(base, n)


def ddpg_sb3(hp: dict[str, Any], venv) -> tuple[Any, dict[str, Any]]:
    """SB3 DDPG with our numbers (SB3 gives it one critic, no delay, no target smoothing)."""
    return "MlpPolicy", {**_off_policy_sb3(hp), "action_noise": _action_noise(hp, venv)}


def td3_sb3(hp: dict[str, Any], venv) -> tuple[Any, dict[str, Any]]:
    """SB3 TD3 with our numbers: twin critics, policy delay, target smoothing, Gaussian exploration.

    Not matched exactly: SB3 counts an update before testing the delay, so its actor (and the targets)
    step on critic updates d, 2d, 3d, ...; ours on 1, 1 + d, 1 + 2d, ... (pipeline/algorithms/td3.py): the
    same rate, one critic update out of phase. SB3 has no setting for it.
    """
    return "MlpPolicy", {
        **_off_policy_sb3(hp, n_critics=2),
        "action_noise": _action_noise(hp, venv),
        "policy_delay": hp["policy_delay"],
        "target_policy_noise": hp["target_policy_noise"],
        "target_noise_clip": hp["target_noise_clip"],
    }


def sac_sb3(hp: dict[str, Any], venv) -> tuple[Any, dict[str, Any]]:
    """SB3 SAC with our numbers: twin soft critics, learned temperature from init_alpha, same target entropy.

    Not matched exactly (SB3 has no setting for any of them):
    - critic loss: SB3 0.5 * sum of the critics' MSE, ours the sum (Adam's steps barely depend on the scale);
    - update order: SB3 steps temperature, critic, actor; ours critic, actor, temperature. Both use the
      temperature from before the step in every loss and one actor sample for the actor and temperature
      losses (SB3 draws it before the critic step, ours after: the actor has not moved), so the updates
      agree in distribution but not draw for draw;
    - the temperature's Adam: SB3 builds it with torch's default betas (0.9, 0.999), ours with
      algorithm.betas; the same numbers while conf/algo/sac.yaml keeps (0.9, 0.999).
    """
    target = hp["target_entropy"]
    return "MlpPolicy", {
        **_off_policy_sb3(hp, n_critics=2),
        "ent_coef": f"auto_{hp['init_alpha']}",  # learned, log_alpha starting at log(init_alpha)
        # ours: target_entropy null means -(number of actions), as SB3's "auto"; said explicitly here
        "target_entropy": -float(venv.action_space.shape[0]) if target is None else target,
    }


def _off_policy_settings(hp: dict[str, Any]) -> list[list[str]]:
    """Hyper-parameter table rows DDPG, TD3 and SAC share."""
    return [
        ["envs", f"train.num_envs={hp['num_envs']}", f"Sb3NavVecEnv of {hp['num_envs']}"],
        [
            "batch, lr, Adam betas",
            f"{hp['batch_size']}, {hp['learning_rate']:g}, {hp['betas']}",
            "batch_size, learning_rate, betas (same)",
        ],
        [
            "gamma, tau, buffer",
            f"{hp['gamma']}, {hp['tau']}, {hp['buffer_size']:,}",
            "gamma, tau, buffer_size (same)",
        ],
        [
            "warm-up (uniform random)",
            f"num_warmup_steps={hp['learning_starts']} env steps",
            f"learning_starts={hp['learning_starts']}",
        ],
        [
            "updates",
            f"updates_per_step={hp['gradient_steps']} per vector step",
            f"train_freq=1 (vector step), gradient_steps={hp['gradient_steps']}",
        ],
    ]


def _noise_setting(hp: dict[str, Any]) -> list[str]:
    return ["exploration noise", f"{hp['noise']}", "VectorizedActionNoise(NormalActionNoise) per env"]


def ddpg_settings(hp: dict[str, Any]) -> list[list[str]]:
    return [
        *_off_policy_settings(hp),
        _noise_setting(hp),
        [
            "networks",
            f"actor 26-{_mlp(hp['pi'])}-2 {hp['activation']} + tanh, critic 28-{_mlp(hp['qf'])}-1",
            "net_arch pi/qf the same, activation_fn",
        ],
    ]


def td3_settings(hp: dict[str, Any]) -> list[list[str]]:
    d = hp["policy_delay"]
    return [
        *_off_policy_settings(hp),
        _noise_setting(hp),
        [
            "delay, target smoothing",
            (
                f"policy_delay={d}, target_noise={hp['target_policy_noise']}, "
                f"noise_clip={hp['target_noise_clip']} (× action scale 1)"
            ),
            (
                f"policy_delay={d}, target_policy_noise={hp['target_policy_noise']}, "
                f"target_noise_clip={hp['target_noise_clip']}"
            ),
        ],
        [
            "networks",
            (
                f"actor 26-{_mlp(hp['pi'])}-2 {hp['activation']} + tanh, "
                f"2 critics 28-{_mlp(hp['qf'])}-1 (actor loss on Q1)"
            ),
            "net_arch pi/qf the same, activation_fn, n_critics=2 (actor loss on Q1)",
        ],
        [
            "not matched exactly",
            f"actor + target steps on critic updates 1, {1 + d}, {1 + 2 * d}, ...",
            f"on updates {d}, {2 * d}, {3 * d}, ... (same rate, one update out of phase; no SB3 setting)",
        ],
    ]


def sac_settings(hp: dict[str, Any]) -> list[list[str]]:
    target = hp["target_entropy"]
    ours_target = "null = −(number of actions) = −2" if target is None else f"{target}"
    betas = tuple(hp["betas"])
    temp_betas = (
        "torch's default (0.9, 0.999), the same"
        if betas == (0.9, 0.999)
        else f"torch's default (0.9, 0.999), not {list(betas)}"
    )
    return [
        *_off_policy_settings(hp),
        [
            "temperature",
            f"learned, init_alpha={hp['init_alpha']}, target_entropy {ours_target}",
            f"ent_coef='auto_{hp['init_alpha']}', target_entropy=-2.0 (explicit)",
        ],
        [
            "exploration",
            "samples the squashed Gaussian policy (no added noise)",
            "the same (action_noise=None, use_sde=False)",
        ],
        [
            "networks",
            (
                f"actor 26-{_mlp(hp['pi'])}-(2 means, 2 log-stds) {hp['activation']}, tanh-squashed, "
                f"log-std in [-20, 2]; 2 critics 28-{_mlp(hp['qf'])}-1"
            ),
            "net_arch pi/qf the same, activation_fn, n_critics=2; mean and log-std heads on the same latent",
        ],
        [
            "not matched exactly",
            (
                "critic loss sum of MSEs; steps critic, actor, temperature; "
                f"temperature Adam betas {list(betas)}"
            ),
            (
                "0.5 × sum of MSEs (Adam: all but scale-free); steps temperature, critic, actor (same α "
                f"and actor sample: equal in distribution, not draw for draw); temperature Adam {temp_betas}"
            ),
        ],
    ]


@dataclass(frozen=True)
class Algo:
    """One compared algorithm, a row of ALGOS: adding one is adding a row (and its conf/algo/<name>.yaml).

    Whether it is on- or off-policy is not said here: it is read from our config (the runner
    conf/algo/<name>.yaml names) and checked against the SB3 class before anything runs.
    """

    name: str
    """conf/algo/<name>.yaml; --algos choice."""
    sb3: str
    """The stable_baselines3 class it is compared with."""
    hparams: Callable[[Any], dict[str, Any]]
    """Our composed config -> the numbers both sides train with."""
    sb3_args: Callable[[dict[str, Any], Any], tuple[Any, dict[str, Any]]]
    """(those numbers, the VecEnv) -> (SB3 policy, SB3's keyword arguments but seed, device, verbose)."""
    settings: Callable[[dict[str, Any]], list[list[str]]]
    """Those numbers -> rows (setting, ours, SB3) of the hyper-parameter table, what is not matched too."""
    target: float
    """Throughput target: env-steps/s ratio ours / SB3."""
    steps: int = 16384
    """Throughput budget in env steps (--steps)."""
    cap: float = 480.0
    """Time-to-solve cap per run, s (--cap)."""
    quick_cap: float = 120.0
    """The cap with --quick."""
    solve_repeats: int = 1
    """Time-to-solve pairs (--solve-repeats); SB3's off-policy runs may take their whole cap."""
    default: bool = False
    """In the default --algos."""

    @property
    def label(self) -> str:
        return self.name.upper()


ALGOS: dict[str, Algo] = {
    spec.name: spec
    for spec in (
        # the issue's targets: PPO 3x, DDPG 2x; TD3 and SAC share DDPG's loop and take its 2x
        Algo(
            "ppo", "PPO", ppo_hparams, ppo_sb3, ppo_settings, 3.0,
            cap=300.0, quick_cap=90.0, solve_repeats=3, default=True,
        ),
        Algo("ddpg", "DDPG", ddpg_hparams, ddpg_sb3, ddpg_settings, 2.0, default=True),
        Algo("td3", "TD3", td3_hparams, td3_sb3, td3_settings, 2.0),
        Algo("sac", "SAC", sac_hparams, sac_sb3, sac_settings, 2.0),
    )
}


def shared_hparams(algo: str, cfg) -> dict[str, Any]:
    """The numbers both sides train with, read from our config (conf/algo/<algo>.yaml and train.num_envs)."""
    return ALGOS[algo].hparams(cfg)


def _activation(name: str):
    from torch import nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
    if name not in table:
        raise ValueError(f"actor.activation is {name!r}; allowed for the SB3 side: {', '.join(table)}.")
    return table[name]


def build_sb3(algo: str, hp: dict[str, Any], venv, seed: int):
    """SB3's class for `algo` with our numbers (see the algo's `sb3_args`)."""
    import stable_baselines3

    spec = ALGOS[algo]
    policy, kwargs = spec.sb3_args(hp, venv)
    return getattr(stable_baselines3, spec.sb3)(policy, venv, **kwargs, seed=seed, device="cpu", verbose=0)


# ----------------------------------------------------------------------------------------------------------
# Worker: one training run, timed


class Stop(Exception):
    """Ends a run from inside its training loop (budget, cap or target reached)."""


class Clock:
    """Training time (evaluation excluded), env-step counts, timestamps ("marks") and evaluations of a run."""

    def __init__(self, prof: Profile, a: argparse.Namespace, env_cfg, warmup: int):
        self.prof, self.a, self.env_cfg, self.warmup = prof, a, env_cfg, warmup
        self.eval_seed = eval_seed()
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
        if self.stop_reason is None and t >= self.a.run_cap:
            self.stop_reason = "cap"

    def evaluate(self, policy_fn) -> None:
        """Success rate of the deterministic policy on the fixed evaluation episodes, clock stopped."""
        from pipeline.evaluate import metrics, rollout

        t = self.train_time()
        t0, cpu0 = time.perf_counter(), time.process_time()
        self.prof.paused = True
        try:
            r, _ = rollout(
                policy_fn(), self.env_cfg, self.a.eval_episodes, self.eval_seed, backend=self.a.eval_backend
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
    """Wrap the profiled methods; count training env steps and episodes at the one engine step both sides
    take, NavVecEnv.step (SB3 reaches it through its VecEnv adapter)."""
    from envs.nav_env import NavVecEnv

    vec_step = NavVecEnv.step

    def counted_step(self, actions):
        out = vec_step(self, actions)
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

def algorithm_profile(cfg, on_pol: bool) -> list[tuple[str, str | None, str, str]]:
    """Profile rows of our algorithm class (algorithm.class_name, module:Class) for its loop kind."""
    module, _, cls = str(cfg.algo.algorithm.class_name).partition(":")
    return [(module, cls, attr, category) for attr, category in ALGORITHM_METHODS[on_pol]]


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
            f"train.torch_threads={a.threads}",
            f"artifacts_dir={tmp}",
            f"tracking.uri=sqlite:///{store}",
            *a.override,
        ],
    )
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=int(cfg.algo.get("num_warmup_steps", 0)))
    missing = instrument(prof, clock, [*PROFILE_OURS, *algorithm_profile(cfg, on_policy(cfg))])
    # our trainers hand control back once per update cycle (on-policy: an iteration; off-policy: a chunk of
    # vector steps): train.run calls on_advance before the first and after each

    def on_advance(trainer) -> None:
        if clock.t_begin is None:
            clock.begin()
            return
        clock.mark()
        clock.maybe_evaluate(trainer.policy)  # the same policy() the train loop hands to on_checkpoint
        if clock.stop_reason:
            raise Stop(clock.stop_reason)

    startup = None
    try:
        t0 = time.perf_counter()
        # checkpoints and MLflow logging as in any run (train.checkpoint_every episodes)
        train.run(cfg, on_advance=on_advance)
    except Stop:
        pass
    finally:
        startup = (clock.t_begin or t0) - _T_PROCESS
        prof.restore()
        shutil.rmtree(tmp, ignore_errors=True)
    return {**clock.result(), "startup_s": round(startup, 2), "not_instrumented": missing}


def train_sb3(a: argparse.Namespace) -> dict[str, Any]:
    """The algo's SB3 class on our VecEnv adapter, stopped by a callback (budget, cap, target)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    import envs
    from envs.sb3 import Sb3NavVecEnv

    spec = ALGOS[a.algo]
    cfg = compose_cfg(a.algo, [f"train.num_envs={a.num_envs}", *a.override])
    hp = shared_hparams(a.algo, cfg)
    # SB3's own loop kind; the parent checked it is our runner's (importing pipeline.train here would add
    # to SB3's start-up)
    on_pol = sb3_on_policy(spec.sb3)
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=hp.get("learning_starts", 0))
    learn = [("stable_baselines3", spec.sb3, "train", "learn")]
    missing = instrument(prof, clock, [*PROFILE_SB3, *PROFILE_SB3_LOOP[on_pol], *learn])
    venv = Sb3NavVecEnv(envs.make(cfg.env, a.num_envs, backend=a.sb3_backend, seed=a.seed))
    model = build_sb3(a.algo, hp, venv, a.seed)
    chunk = int(cfg.train.off_policy_chunk_steps)  # timestamps as often as our off-policy trainer hands back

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
            if on_pol and self.vector_steps > 0:
                clock.mark()
                clock.maybe_evaluate(policy_fn)

        def _on_step(self) -> bool:
            self.vector_steps += 1
            if not on_pol and self.vector_steps % chunk == 0:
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
    budget = a.steps[algo]
    cap = a.cap[algo] if phase == "solve" else a.throughput_cap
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
        "--sb3-backend",
        a.sb3_backend,
        "--run-cap",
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
                cap = a.cap[algo] if phase == "solve" else a.throughput_cap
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


def _cfg(a: argparse.Namespace, algo: str):
    return compose_cfg(algo, [f"train.num_envs={a.num_envs}", *a.override])


def check_algos(a: argparse.Namespace) -> dict[str, bool]:
    """Each algo's loop kind (True: on-policy) from our config, checked against its SB3 class; fails early."""
    kinds = {}
    for algo in a.algos:
        spec, cfg = ALGOS[algo], _cfg(a, algo)
        ours, theirs = on_policy(cfg), sb3_on_policy(spec.sb3)
        if ours != theirs:
            kind = lambda on: "on-policy" if on else "off-policy"  # noqa: E731
            raise SystemExit(
                f"error: our {algo} is {kind(ours)} (conf/algo/{algo}.yaml's runner) but stable_baselines3."
                f"{spec.sb3} is {kind(theirs)}; allowed: an SB3 class of the same kind in ALGOS."
            )
        spec.hparams(cfg)  # a config the mapping cannot read fails here, before any run
        kinds[algo] = ours
    return kinds


def hparam_table(a: argparse.Namespace) -> str:
    """Both sides' settings, from the same config."""
    rows = []
    for algo in a.algos:
        spec = ALGOS[algo]
        rows += [[spec.label, *row] for row in spec.settings(shared_hparams(algo, _cfg(a, algo)))]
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
            f"batched ({a.num_envs} envs in one VecEnv)",
            f"{a.sb3_backend} ({a.num_envs} envs in one VecEnv, through envs.sb3.Sb3NavVecEnv)",
        ],
        ["both", "threads", "torch 1 thread, OMP/MKL 1", "torch 1 thread, OMP/MKL 1"],
    ]
    return markdown_table(["algo", "setting", "ours (conf/algo)", "SB3"], rows, "llll")


def throughput_tables(a: argparse.Namespace, pairs: dict[str, list[tuple[dict, dict]]]) -> tuple[str, str]:
    rows, prof_rows = [], []
    for algo, ps in pairs.items():
        spec = ALGOS[algo]
        ok = [(o, s) for o, s in ps if _ok(o) and _ok(s)]
        ratios = [o["steps_per_s"] / s["steps_per_s"] for o, s in ok]
        med = median(ratios)
        verdict = "–" if med is None else ("met" if med >= spec.target else "missed")
        errs = [r["error"] for p in ps for r in p if "error" in r]
        rows.append(
            [
                spec.label,
                spread((o["steps_per_s"] for o, _ in ps if _ok(o)), ",.0f"),
                spread((s["steps_per_s"] for _, s in ps if _ok(s)), ",.0f"),
                spread(ratios),
                spread(o["steps_per_cpu_s"] / s["steps_per_cpu_s"] for o, s in ok),
                f"≥ {spec.target:g}×",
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
                    f"{spec.label} {side}",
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
        cap = a.cap[algo]
        for o, s in ps:
            if "error" not in o and "error" not in s and o["reached"] and s["reached"]:
                ratio = f"{s['reached']['t'] / o['reached']['t']:.2f}"
            elif "error" not in o and "error" not in s and o["reached"]:
                ratio = f"> {cap / o['reached']['t']:.2f}"
            else:
                ratio = "–"
            rows.append(
                [
                    ALGOS[algo].label,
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
    "env-steps/s over the window after the first update cycle ({windows}), up to a budget of {budgets} env "
    "steps; no evaluation. "
    "Cells: median (min–max); the ratio is taken within each pair (the verdict reads it); per CPU-second "
    "divides by each worker's own CPU time instead, which other processes on the machine disturb less. "
    "Peak RSS: the worker process (median over the runs)."
)
PROFILE_NOTE = (
    "Where the time goes (same window, median share of wall time, µs per env step in brackets): env = the "
    "engine step (SB3: with its VecEnv adapter's numpy arrays and infos), act = policy forward and storing "
    "transitions, learn = the update's forward, loss and bookkeeping (GAE included), backward = "
    "`Tensor.backward`, optimizer = `Adam.step`, logging = episode recorder, MLflow metrics and "
    "checkpoints / SB3 logger and episode-info buffer, other = the rest of the loop."
)
SOLVE_NOTE = (
    "Training wall time (evaluation excluded; start-up excluded and shown apart) until the first evaluation "
    "at ≥ {target:.0%}: `pipeline.evaluate.rollout` of the deterministic policy, {episodes} single-goal "
    "episodes on the {backend} engine, seed {seed} for every evaluation of both sides, every {every:,} "
    "training env steps (checked once per update cycle). Caps: {caps} "
    'of training per run; "not reached in T" is what it says.'
)


def per_algo(ap: argparse.ArgumentParser, flag: str, values: list[str], defaults: dict, cast, low: float):
    """`--flag [ALGO=]VALUE ...` over the defaults: ALGO=VALUE sets that algo, a bare VALUE every algo."""
    out = dict(defaults)
    for item in values:
        name, sep, text = item.rpartition("=")
        if sep and name not in ALGOS:
            ap.error(f"{flag} {item}: unknown algo {name!r}; allowed: {', '.join(ALGOS)}")
        try:
            value = cast(text)
        except ValueError:
            value = None
        if value is None or not value >= low:
            ap.error(f"{flag} {item}: {text!r} is invalid; allowed: a number >= {low:g}, as [ALGO=]VALUE")
        for algo in [name] if sep else ALGOS:
            out[algo] = value
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--algos",
        nargs="+",
        default=[n for n, s in ALGOS.items() if s.default],
        choices=[*ALGOS, "all"],
        help="algorithms to compare (all: every row of ALGOS)",
    )
    ap.add_argument("--repeats", type=int, help="throughput pairs per algo (default 3; --quick: 1)")
    ap.add_argument(
        "--solve-repeats",
        nargs="+",
        default=[],
        metavar="[ALGO=]N",
        help=(
            "time-to-solve pairs (default "
            + ", ".join(f"{n}={s.solve_repeats}" for n, s in ALGOS.items())
            + "; --quick: 1; 0: skip); SB3's off-policy runs may take their whole cap"
        ),
    )
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument(
        "--steps",
        nargs="+",
        default=[],
        metavar="[ALGO=]N",
        help=(
            "throughput budget in env steps (default "
            + ", ".join(f"{n}={s.steps}" for n, s in ALGOS.items())
            + "; PPO: 4 iterations of 16 envs)"
        ),
    )
    ap.add_argument(
        "--throughput-cap", type=float, default=120.0, help="wall-clock cap of a throughput run, s"
    )
    ap.add_argument(
        "--cap",
        nargs="+",
        default=[],
        metavar="[ALGO=]SECONDS",
        help=(
            "time-to-solve cap per run, s (default "
            + ", ".join(f"{n}={s.cap:g}" for n, s in ALGOS.items())
            + "; --quick: "
            + ", ".join(f"{n}={s.quick_cap:g}" for n, s in ALGOS.items())
            + ")"
        ),
    )
    ap.add_argument("--target", type=float, default=0.8, help="evaluated success rate to reach")
    ap.add_argument("--eval-every", type=int, default=8192, help="training env steps between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--eval-backend", default="batched", help="engine of the evaluations (both sides)")
    ap.add_argument("--shaping", default="none", help="our shaping (SB3 has none)")
    ap.add_argument("--sb3-backend", default="batched", help="engine under SB3's VecEnv adapter")
    ap.add_argument(
        "--override", action="append", default=[], help="extra Hydra override for both sides' config"
    )
    ap.add_argument(
        "--quick", action="store_true", help="1 pair per algo and phase, each algo's quick cap (see --cap)"
    )
    ap.add_argument("--json", type=Path, help="also write every run's raw result here")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument("--inprocess", action="store_true", help="run the workers in this process (smoke tests)")
    ap.add_argument("--worker", choices=["ours", "sb3"], help=argparse.SUPPRESS)
    ap.add_argument("--store", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--algo", choices=list(ALGOS), help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--run-cap", type=float, help=argparse.SUPPRESS)  # one worker's wall-clock cap, s
    ap.add_argument("--max-env-steps", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)  # a worker's torch threads
    a = ap.parse_args(argv)
    if a.worker:
        pin_threads(a.threads)
        emit((train_ours if a.worker == "ours" else train_sb3)(a))
        return
    if importlib.util.find_spec("stable_baselines3") is None:
        raise SystemExit(
            "error: stable-baselines3 is not installed; allowed: install the bench extra "
            "(pip install -e '.[bench]') to compare against it."
        )
    # the table's defaults, then --quick's, then what the command line says
    a.algos = list(dict.fromkeys(n for x in a.algos for n in (ALGOS if x == "all" else [x])))
    solve_defaults = {n: 1 if a.quick else s.solve_repeats for n, s in ALGOS.items()}
    cap_defaults = {n: s.quick_cap if a.quick else s.cap for n, s in ALGOS.items()}
    a.solve_repeats = per_algo(ap, "--solve-repeats", a.solve_repeats, solve_defaults, int, 0)
    a.steps = per_algo(ap, "--steps", a.steps, {n: s.steps for n, s in ALGOS.items()}, int, 1)
    a.cap = per_algo(ap, "--cap", a.cap, cap_defaults, float, 0)
    if a.repeats is None:
        a.repeats = 1 if a.quick else 3
    a.on_policy = check_algos(a)
    labels = [ALGOS[x].label for x in a.algos]

    t0 = time.perf_counter()
    # one MLflow store for all our runs of this invocation, as a user's project has one
    store_dir = Path(tempfile.mkdtemp(prefix="bench-mlflow-"))
    solve_repeats = {x: a.solve_repeats[x] for x in a.algos}
    try:
        through = run_phase(a, "throughput", {x: a.repeats for x in a.algos}, store_dir / "mlflow.db")
        solve = {}
        if any(solve_repeats.values()):
            solve = run_phase(a, "solve", solve_repeats, store_dir / "mlflow.db")
    finally:
        shutil.rmtree(store_dir, ignore_errors=True)
    table, prof = throughput_tables(a, through)
    windows = "; ".join(
        f"{ALGOS[x].label}: " + ("after iteration 1" if a.on_policy[x] else "after the random warm-up")
        for x in a.algos
    )
    body = [
        f"## 2. Training: our {' / '.join(labels)} vs Stable-Baselines3 on the same world",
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
        THROUGHPUT_NOTE.format(
            windows=windows, budgets=" / ".join(f"{a.steps[x]:,} ({ALGOS[x].label})" for x in a.algos)
        ),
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
                f"({', '.join(f'{solve_repeats[x]} {ALGOS[x].label}' for x in a.algos)} interleaved pair(s))"
            ),
            "",
            SOLVE_NOTE.format(
                target=a.target,
                episodes=a.eval_episodes,
                backend=a.eval_backend,
                seed=eval_seed(),
                every=a.eval_every,
                caps=", ".join(f"{ALGOS[x].label} {a.cap[x]:.0f} s" for x in a.algos),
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
