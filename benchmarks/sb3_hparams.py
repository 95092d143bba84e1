"""The ours -> SB3 hyper-parameter map of benchmarks/train_vs_sb3.py, as data: PARAMS, one table for the four
algorithms, says for each number both sides train with where our composed config holds it
(conf/algo/<algo>.yaml, train.num_envs), which SB3 argument takes it and how each side converts it;
`shared_hparams` and `sb3_arguments` read it. ALGOS has one row per compared algorithm: its SB3 class and
policy, and the rows of the settings table (what SB3 cannot match exactly, too)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from omegaconf import OmegaConf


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


# --- the map ------------------------------------------------------------------------------------------------


def _plain(convert: Callable[[Any], Any]) -> Callable[[Any, Any], Any]:
    """A converter of the value alone (the config or VecEnv beside it is not needed)."""
    return lambda value, _: convert(value)


def _fixed(value: Any) -> Callable[[Any, Any], Any]:
    """A constant of the comparison, the same on both sides, read from no key."""
    return lambda _, __: value


_INT, _FLOAT, _LIST, _SAME = _plain(int), _plain(float), _plain(list), _plain(lambda v: v)
_FLOATS = _plain(lambda v: [float(x) for x in v])


def _ppo_batch(_, cfg) -> int:
    """SB3's batch_size = num_envs * n_steps / num_mini_batches, num_mini_batches by the runner's own rule
    (algo.mini_batch_size sets it), read from the runner's train cfg."""
    from pipeline.runners.on_policy import OnPolicyRunner

    n = int(cfg.train.num_envs)
    mini = int(OnPolicyRunner.train_cfg(cfg.algo, cfg.shaping, n).cfg["algorithm"]["num_mini_batches"])
    return n * (int(cfg.algo.num_steps_per_env) - 1) // mini


def _action_noise(noise: dict[str, Any], venv):
    """Our exploration noise config as SB3's: one independent process per env."""
    import numpy as np
    from stable_baselines3.common.noise import (
        NormalActionNoise,
        OrnsteinUhlenbeckActionNoise,
        VectorizedActionNoise,
    )

    noise_cfg = dict(noise)
    kind, dim = noise_cfg.pop("type", "gaussian"), venv.action_space.shape[0]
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
    return VectorizedActionNoise(base, venv.num_envs)


def _activation(name: str):
    from torch import nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
    if name not in table:
        raise ValueError(f"actor.activation is {name!r}; allowed for the SB3 side: {', '.join(table)}.")
    return table[name]


def _value_clip(clip_param, cfg) -> float | None:
    """PPO's value clip: clip_param where algorithm.use_clipped_value_loss, else none."""
    return float(clip_param) if cfg.algo.algorithm.use_clipped_value_loss else None


def _entropy_target(target: float | None, venv) -> float:
    """SAC's entropy target; ours null: -(number of actions)."""
    return -float(venv.action_space.shape[0]) if target is None else target


_OPTIONAL_FLOAT = _plain(lambda v: None if v is None else float(v))
_POLICY = "policy_kwargs"
ALL, OFF_POLICY = ("ppo", "ddpg", "td3", "sac"), ("ddpg", "td3", "sac")
PPO, TD3, SAC = ("ppo",), ("td3",), ("sac",)


@dataclass(frozen=True)
class Param:
    """One row of PARAMS: a number both sides train with."""

    name: str
    """Its key in the numbers `shared_hparams` returns (the settings rows read them by it)."""
    ours: str | None
    """Where our composed config holds it (a dotted key); None: a constant of the comparison."""
    read: Callable[[Any, Any], Any]
    """(the value at `ours`, the whole config) -> the number."""
    sb3: str | None
    """The SB3 keyword argument that takes it, dotted into nested dicts (policy_kwargs.net_arch.pi); None:
    none (ours only, or said in the table)."""
    algos: tuple[str, ...] = ALL
    """The ALGOS rows it applies to."""
    write: Callable[[Any, Any], Any] = _SAME
    """(the number, SB3's VecEnv) -> SB3's value."""


PARAMS: tuple[Param, ...] = (
    Param("num_envs", "train.num_envs", _INT, None),
    Param("learning_rate", "algo.algorithm.learning_rate", _FLOAT, "learning_rate"),
    # actor and critic Adam (SB3's off-policy Adam keeps torch's eps=1e-8, as ours)
    Param("betas", "algo.algorithm.betas", _FLOATS, f"{_POLICY}.optimizer_kwargs.betas", write=_plain(tuple)),
    Param("gamma", "algo.algorithm.gamma", _FLOAT, "gamma"),
    Param("pi", "algo.actor.hidden_dims", _LIST, f"{_POLICY}.net_arch.pi"),
    Param("activation", "algo.actor.activation", _SAME, f"{_POLICY}.activation_fn",
          write=_plain(_activation)),
    # --- PPO
    # ours: the last env step of a rollout is look-ahead only
    Param("n_steps", "algo.num_steps_per_env", _plain(lambda v: int(v) - 1), "n_steps", PPO),
    Param("batch_size", "algo.algorithm.num_mini_batches", _ppo_batch, "batch_size", PPO),
    Param("n_epochs", "algo.algorithm.num_learning_epochs", _INT, "n_epochs", PPO),
    Param("gae_lambda", "algo.algorithm.lam", _FLOAT, "gae_lambda", PPO),
    Param("clip_range", "algo.algorithm.clip_param", _FLOAT, "clip_range", PPO),
    Param("clip_range_vf", "algo.algorithm.clip_param", _value_clip, "clip_range_vf", PPO),
    Param("ent_coef", "algo.algorithm.entropy_coef", _FLOAT, "ent_coef", PPO),
    Param("vf_coef", "algo.algorithm.value_loss_coef", _FLOAT, "vf_coef", PPO),
    Param("max_grad_norm", "algo.algorithm.max_grad_norm", _FLOAT, "max_grad_norm", PPO),
    Param("init_std", "algo.actor.distribution_cfg.init_std", _FLOAT, f"{_POLICY}.log_std_init", PPO,
          write=_plain(math.log)),
    Param("vf", "algo.critic.hidden_dims", _LIST, f"{_POLICY}.net_arch.vf", PPO),
    # SB3 defaults PPO's Adam to eps=1e-5 (ours: torch's 1e-8); same Adam on both sides
    Param("adam_eps", None, _fixed(1e-8), f"{_POLICY}.optimizer_kwargs.eps", PPO),
    # --- DDPG, TD3, SAC: replay, warm-up, updates per vector step, networks
    Param("batch_size", "algo.algorithm.batch_size", _INT, "batch_size", OFF_POLICY),
    Param("tau", "algo.algorithm.tau", _FLOAT, "tau", OFF_POLICY),
    Param("buffer_size", "algo.algorithm.buffer_size", _INT, "buffer_size", OFF_POLICY),
    Param("learning_starts", "algo.num_warmup_steps", _INT, "learning_starts", OFF_POLICY),
    Param("gradient_steps", "algo.updates_per_step", _INT, "gradient_steps", OFF_POLICY),
    # train_freq=1 is one vector step of all envs, as our updates_per_step
    Param("train_freq", None, _fixed(1), "train_freq", OFF_POLICY),
    Param("qf", "algo.critic.hidden_dims", _LIST, f"{_POLICY}.net_arch.qf", OFF_POLICY),
    Param("noise", "algo.algorithm.noise", _plain(dict), "action_noise", ("ddpg", "td3"),
          write=_action_noise),
    # SB3 gives DDPG one critic; TD3 and SAC twin critics, as ours
    Param("n_critics", None, _fixed(2), f"{_POLICY}.n_critics", ("td3", "sac")),
    # --- TD3: ours in units of the action scale; SB3 in its [-1, 1] action space; our actions are in [-1, 1]
    Param("policy_delay", "algo.algorithm.policy_delay", _INT, "policy_delay", TD3),
    Param("target_policy_noise", "algo.algorithm.target_noise", _FLOAT, "target_policy_noise", TD3),
    Param("target_noise_clip", "algo.algorithm.noise_clip", _FLOAT, "target_noise_clip", TD3),
    # --- SAC: learned temperature, log_alpha starting at log(init_alpha)
    Param("init_alpha", "algo.algorithm.init_alpha", _FLOAT, "ent_coef", SAC, write=_plain("auto_{}".format)),
    # ours: target_entropy null means -(number of actions), as SB3's "auto"; said explicitly to SB3
    Param("target_entropy", "algo.algorithm.target_entropy", _OPTIONAL_FLOAT, "target_entropy", SAC,
          write=_entropy_target),
)
"""The ours -> SB3 map: every number both sides train with, for the four algorithms (a new one: its rows here
and its row of ALGOS). What SB3 cannot match exactly is in each algorithm's settings rows."""

_ABSENT = object()


def shared_hparams(algo: str, cfg) -> dict[str, Any]:
    """The numbers both sides train with: PARAMS' rows for `algo`, each read at its key of our config."""
    values = {}
    for p in PARAMS:
        if algo in p.algos:
            value = None if p.ours is None else OmegaConf.select(cfg, p.ours, default=_ABSENT)
            if value is _ABSENT:
                raise SystemExit(f"error: our config for {algo} has no {p.ours}, which the ours -> SB3 map "
                                 f"(benchmarks/sb3_hparams.PARAMS, {p.name}) reads.")
            values[p.name] = p.read(value, cfg)
    return values


def sb3_arguments(algo: str, hp: dict[str, Any], venv) -> dict[str, Any]:
    """SB3's keyword arguments but seed, device and verbose: PARAMS' rows for `algo` that name one."""
    kwargs: dict[str, Any] = {}
    for p in PARAMS:
        if algo in p.algos and p.sb3 is not None:
            *outer, key = p.sb3.split(".")
            node = kwargs
            for k in outer:
                node = node.setdefault(k, {})
            node[key] = p.write(hp[p.name], venv)
    return kwargs


def tanh_mean_policy():
    """SB3's MlpPolicy for PPO with a tanh on the Gaussian mean, as our actor's last_activation: tanh."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class TanhMeanPolicy(ActorCriticPolicy):
        """SB3's MlpPolicy with a tanh on the Gaussian mean, as our actor's last_activation: tanh."""

        def _build(self, lr_schedule) -> None:
            super()._build(lr_schedule)
            # the optimizer holds the Linear's parameters already; wrapping it adds none
            self.action_net = nn.Sequential(self.action_net, nn.Tanh())

    return TanhMeanPolicy


# --- the settings table -------------------------------------------------------------------------------------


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
    """TD3's rows. Not matched exactly: SB3 counts an update before testing the delay, so its actor (and
    the targets) step on critic updates d, 2d, 3d, ...; ours on 1, 1 + d, 1 + 2d, ...
    (pipeline/algorithms/td3.py): the same rate, one critic update out of phase. SB3 has no setting for it."""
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
    """SAC's rows. Not matched exactly (SB3 has no setting for any of them):
    - critic loss: SB3 0.5 * sum of the critics' MSE, ours the sum (Adam's steps barely depend on the scale);
    - update order: SB3 steps temperature, critic, actor; ours critic, actor, temperature. Both use the
      temperature from before the step in every loss and one actor sample for the actor and temperature
      losses (SB3 draws it before the critic step, ours after: the actor has not moved), so the updates
      agree in distribution but not draw for draw;
    - the temperature's Adam: SB3 builds it with torch's default betas (0.9, 0.999), ours with
      algorithm.betas; the same numbers while conf/algo/sac.yaml keeps (0.9, 0.999).
    """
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
    settings: Callable[[dict[str, Any]], list[list[str]]]
    """The numbers both sides train with (`shared_hparams`) -> rows (setting, ours, SB3) of the
    hyper-parameter table, what is not matched too."""
    target: float
    """Throughput target: env-steps/s ratio ours / SB3."""
    policy: str | Callable[[], Any] = "MlpPolicy"
    """SB3's policy: a name, or a function that builds the class (SB3 is imported only then)."""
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
            "ppo", "PPO", ppo_settings, 3.0, policy=tanh_mean_policy,
            cap=300.0, quick_cap=90.0, solve_repeats=3, default=True,
        ),
        Algo("ddpg", "DDPG", ddpg_settings, 2.0, default=True),
        Algo("td3", "TD3", td3_settings, 2.0),
        Algo("sac", "SAC", sac_settings, 2.0),
    )
}


def build_sb3(algo: str, hp: dict[str, Any], venv, seed: int):
    """SB3's class for `algo` with our numbers (`sb3_arguments`) and its policy."""
    import stable_baselines3

    spec = ALGOS[algo]
    policy = spec.policy() if callable(spec.policy) else spec.policy
    kwargs = sb3_arguments(algo, hp, venv)
    return getattr(stable_baselines3, spec.sb3)(policy, venv, **kwargs, seed=seed, device="cpu", verbose=0)
