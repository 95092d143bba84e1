"""PPO from rsl-rl-lib 5.5 for the paper: Adam's betas, time-outs bootstrapped from the pre-reset observation, and a
critic hook for value shaping.

``ShapedPPO`` subclasses ``rsl_rl.algorithms.PPO``; the train stage's runner
(``pipeline.runners.on_policy:OnPolicyRunner``: rsl_rl's pieces with the shaping hold-back) builds it from the
``class_name`` string ``"pipeline.algorithms.ppo:ShapedPPO"`` (rsl_rl resolves ``"module:Attr"``
strings with importlib, see ``rsl_rl.utils.resolve_callable``).

Building and running it for our env::

    import envs
    from pipeline.runners.on_policy import OnPolicyRunner

    env = envs.make(env_cfg, num_envs=1, seed=0)
    spec = OnPolicyRunner.train_cfg(algo_cfg, shaping_cfg, 1)  # conf/algo/ppo.yaml + conf/shaping/*.yaml
    runner = OnPolicyRunner(env, spec, device="cpu")
    for _ in range(100):
        runner.advance()  # one rollout, shaped by the runner, and one update

The train cfg is rsl_rl's nested dict:

- ``num_steps_per_env``: env steps per rollout. The last one is look-ahead only (see below), so each
  update trains on ``(num_steps_per_env - 1) * num_envs`` transitions, in ``num_mini_batches``
  mini-batches (paper: 32 per mini-batch, e.g. 257 steps x 1 env / 8).
- ``obs_groups``: ``{"actor": ["policy"], "critic": ["policy"]}``; our env has the single group "policy".
- ``algorithm``: ``class_name`` plus the keyword arguments of ``ShapedPPO`` (rsl_rl's PPO names:
  clip_param, gamma, lam, num_learning_epochs, num_mini_batches, learning_rate, ... and ours:
  ``betas``; ``shaping`` is set by the runner, the critic hook).
- ``actor`` / ``critic``: ``class_name`` plus the keyword arguments of the model (``PaperMLPModel``).
- optional: ``logger`` (a ``{"class_name": ...}`` LogWriter dict, default tensorboard), ``check_for_nan``,
  ``torch_compile_mode``, ``run_name``. ``multi_gpu`` is written by the runner itself.

Shaping is the runner's (``pipeline.runners.on_policy``): it holds each env step back until the next one
is known and hands it over shaped, through rsl_rl's own ``process_env_step``, so any rsl_rl on-policy
algorithm trains on shaped rewards. The last env step of each rollout is look-ahead only: its reward and
done complete the shaping of step T - 1, and the value of its observation bootstraps GAE. Every shaped
reward is exact and every stored transition on-policy; the price is one env step in
``num_steps_per_env`` that is not trained on. ``ShapedPPO`` adds the critic hook (``value_shaping``):
for ``lyapunov_value`` the critic's estimates in GAE are Lyapunov-shaped.

Time-outs: where ``extras["terminal_obs"]`` is given, the truncated step is bootstrapped with
gamma * V(s'_t) of the pre-reset observation (rsl_rl uses V(s_t)); the shaping itself treats a
time-out as the episode's end, as the formula's (1 - d_t) says.
"""

from __future__ import annotations

from itertools import chain

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules import GaussianDistribution
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import resolve_nn_activation
from tensordict import TensorDict

from pipeline.shaping import Shaping


class PaperMLPModel(MLPModel):
    """rsl_rl's ``MLPModel`` with an optional activation on its output (the poster's tanh actor head).

    With a ``GaussianDistribution`` the activation bounds the mean: mean = tanh(MLP(s)).
    """

    def __init__(self, *args, last_activation: str | None = None, **kwargs) -> None:
        """Build the MLPModel, then append ``last_activation`` (e.g. "tanh") to its MLP.

        Raises:
            ValueError: If ``last_activation`` is set with a distribution other than GaussianDistribution.
        """
        super().__init__(*args, **kwargs)
        if last_activation is None:
            return
        if self.distribution is not None and type(self.distribution) is not GaussianDistribution:
            raise ValueError(
                f"actor.last_activation is {last_activation!r} with {type(self.distribution).__name__};"
                " allowed: null, or any activation with GaussianDistribution (it would squash the"
                " distribution's parameters)."
            )
        self.mlp.append(resolve_nn_activation(last_activation))


def gae(
    rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, gamma: float, lam: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout.

    Args:
        rewards: r_t for t = 0..T-1. Shape [T, N].
        values: V_t for t = 0..T (V_T bootstraps the last step). Shape [T + 1, N].
        dones: d_t for t = 0..T-1. Shape [T, N].
        gamma: Discount factor.
        lam: GAE lambda.

    Returns:
        Advantages A_t and returns R_t = A_t + V_t, each [T, N].
    """
    not_done = 1.0 - dones.float()
    advantages = torch.zeros_like(rewards)
    advantage = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        # TD error: delta_t = r_t + gamma * (1 - d_t) * V_{t+1} - V_t
        delta = rewards[t] + gamma * not_done[t] * values[t + 1] - values[t]
        # A_t = delta_t + gamma * lam * (1 - d_t) * A_{t+1}
        advantage = delta + gamma * lam * not_done[t] * advantage
        advantages[t] = advantage
    # R_t = A_t + V_t
    return advantages, advantages + values[:-1]


class ShapedPPO(PPO):
    """rsl_rl PPO with Adam's betas, time-outs bootstrapped from the pre-reset observation, and a critic hook:
    GAE over Lyapunov-shaped critic estimates for ``lyapunov_value``."""

    value_shaping = True
    """The critic hook: the runner passes a shaping of the critic's estimates as ``shaping``."""

    def __init__(
        self,
        actor: MLPModel,
        critic: MLPModel,
        storage: RolloutStorage,
        shaping: Shaping | None = None,
        betas: tuple[float, float] | list[float] = (0.9, 0.999),
        obs_group: str = "policy",
        **kwargs,
    ) -> None:
        """Build rsl_rl's PPO, then set Adam's betas and bind the shaping's value term.

        Args:
            actor: Actor model.
            critic: Critic model.
            storage: Rollout storage (the runner sizes it to the stored steps, ``num_steps_per_env - 1``).
            shaping: The run's Shaping (``pipeline.shaping``; None: ``none``): read only for its value term;
                the runner applies its reward term before ``process_env_step``.
            betas: Adam's (beta1, beta2); rsl_rl's PPO builds Adam with torch's defaults, no way to pass them.
            obs_group: Observation group that ``extras["terminal_obs"]`` refers to.
            **kwargs: rsl_rl ``PPO`` arguments (clip_param, gamma, lam, learning_rate, ...).

        Raises:
            ValueError: For an RND config.
        """
        if kwargs.get("rnd_cfg"):
            raise ValueError(
                "algorithm.rnd_cfg is set; allowed: null (ShapedPPO does not shape intrinsic rewards)."
            )
        super().__init__(actor, critic, storage, **kwargs)
        betas = tuple(float(b) for b in betas)
        if type(self.optimizer) is torch.optim.Adam:
            # rsl_rl builds Adam by name, with torch's default betas and its per-tensor loop; the same Adam
            # as one fused kernel over all parameters is ~4% of PPO's training time faster on a CPU
            self.optimizer = torch.optim.Adam(
                chain(self.actor.parameters(), self.critic.parameters()), lr=self.learning_rate, betas=betas,
                fused=True,
            )
        # Adam's betas on any optimizer rsl_rl built (Adam reads them from its param groups every step)
        for group in self.optimizer.param_groups:
            group["betas"] = betas
        self.shaping = shaping if shaping is not None else Shaping(None, self.gamma)
        self.obs_group = obs_group

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        """Store one step (rewards already shaped by the runner); a time-out adds gamma * V(s'_t)."""
        self.transition.rewards = rewards.clone()
        self.transition.dones = dones
        time_outs = extras.get("time_outs")
        if time_outs is not None and bool(time_outs.any()):
            # Time-out bootstrap: gamma * V(s'_t) of the pre-reset observation (V(s_t), as rsl_rl, without it)
            next_values = self.transition.values.squeeze(-1)
            if "terminal_obs" in extras:
                returned_obs = obs[self.obs_group].to(self.device)
                next_obs = torch.where(dones.to(self.device).bool().unsqueeze(-1),
                                       extras["terminal_obs"].to(self.device), returned_obs)
                next_values = self.critic(TensorDict({self.obs_group: next_obs}, batch_size=[next_obs.shape[0]]))
                next_values = next_values.detach().squeeze(-1)
            self.transition.rewards = rewards + self.gamma * time_outs.to(self.device).float() * next_values
        self.storage.add_transition(self.transition)
        self.transition.clear()

    def compute_returns(self, obs: TensorDict, lookahead: dict[str, torch.Tensor] | None = None) -> None:
        """Fill the storage's returns and advantages by GAE over its (shaped) rewards.

        Args:
            obs: s_T, where the rollout's look-ahead step acted: V(s_T) bootstraps the last stored step.
            lookahead: For a value shaping, the look-ahead step's ``dones`` (d_T) and ``next_obs`` (the
                observation it returned, whose value V_{T+1} completes L_T).
        """
        st = self.storage
        # V_0 .. V_T: the stored steps' estimates and the bootstrap
        values = torch.cat((st.values.squeeze(-1), self.critic(obs).detach().squeeze(-1)[None]))
        dones = st.dones.squeeze(-1).float()
        if self.shaping.shapes_values:
            if lookahead is None:
                raise RuntimeError(f"shaping {self.shaping.name!r} needs compute_returns(obs, lookahead).")
            # L_0 .. L_T from V_0 .. V_{T+1} and d_0 .. d_T
            next_value = self.critic(TensorDict({self.obs_group: lookahead["next_obs"]}, batch_size=[len(dones[0])]))
            values = self.shaping.values(torch.cat((values, next_value.detach().squeeze(-1)[None])),
                                         torch.cat((dones, lookahead["dones"][None])))
        advantages, returns = gae(st.rewards.squeeze(-1), values, dones, self.gamma, self.lam)
        st.returns.copy_(returns.unsqueeze(-1))
        st.advantages = advantages.unsqueeze(-1)
        # Normalised advantages: (A - mean(A)) / (std(A) + 1e-8), unless done per mini-batch
        if not self.normalize_advantage_per_mini_batch:
            st.advantages = (st.advantages - st.advantages.mean()) / (st.advantages.std() + 1e-8)
