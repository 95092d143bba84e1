"""The ours -> SB3 hyper-parameter map of benchmarks/train_vs_sb3.py: one row of ALGOS per compared algorithm,
each reading the numbers both sides train with from our composed config (conf/algo/<algo>.yaml,
train.num_envs) and turning them into SB3's arguments and the rows of the settings table (what SB3 cannot
match exactly, too)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any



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


def off_policy_sb3(hp: dict[str, Any], n_critics: int | None = None) -> dict[str, Any]:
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
    return "MlpPolicy", {**off_policy_sb3(hp), "action_noise": _action_noise(hp, venv)}


def td3_sb3(hp: dict[str, Any], venv) -> tuple[Any, dict[str, Any]]:
    """SB3 TD3 with our numbers: twin critics, policy delay, target smoothing, Gaussian exploration.

    Not matched exactly: SB3 counts an update before testing the delay, so its actor (and the targets)
    step on critic updates d, 2d, 3d, ...; ours on 1, 1 + d, 1 + 2d, ... (pipeline/algorithms/td3.py): the
    same rate, one critic update out of phase. SB3 has no setting for it.
    """
    return "MlpPolicy", {
        **off_policy_sb3(hp, n_critics=2),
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
        **off_policy_sb3(hp, n_critics=2),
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
