"""SAC (Haarnoja et al. 2018) beside DDPG: squashed Gaussian policy, twin soft critics, learned temperature.

Run it through ``pipeline.runners.OffPolicyRunner`` with ``class_name: pipeline.algorithms.sac:SAC``
(``conf/algo/sac.yaml``). It is a ``DDPG`` subclass and keeps DDPG's replay buffer, its replay of the
runner's held-back, shaped transitions, its uniform warm-up and its speed habits. It explores by sampling
its own policy (no added noise) and has no target policy. The update, per sampled batch:

    a' ~ pi(.|s'),  V_{t+1} = min(Q1', Q2')(s', a') - alpha * log pi(a'|s')        (soft value)
    y = r~_t + gamma * (1 - terminated_t) * L_{t+1},   critic loss sum_i mean (L^i_t - y)^2
    a ~ pi(.|s),    actor loss mean(alpha * log pi(a|s) - min(Q1, Q2)(s, a))     (critics frozen)
    temperature loss -mean(log_alpha * (log pi(a|s) + target_entropy))          (log pi detached)

with L^i_t = Q_i(s_t, a_t) and L_{t+1} = V_{t+1}, or both Lyapunov-shaped for ``lyapunov_value``
(which also samples a fresh a'_{t+1} ~ pi(.|s'_{t+1}) for V_{t+2} at the buffer's ``next_next_obs``),
then a Polyak update of both target critics.

``update()`` returns ``{"critic", "actor", "temperature", "alpha"}`` (0-d tensors): the three losses
and the temperature alpha used in this update (a value, not a loss).

The policy network's ``forward`` is the deterministic action tanh(mean(s)) * action_scale + action_bias,
so ``get_policy()`` returns the actor itself (its weights, never a stale copy); ``sample`` draws the
exploring actions with their log-probabilities.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from tensordict import TensorDict

from pipeline.algorithms.ddpg import DDPG, Actor, ReplayBuffer
from pipeline.algorithms.td3 import (
    TwinCritic,
    clipped_double_q,
    lookahead_obs,
    twin_critic_step,
)

LOG_STD_MIN = -20.0
"""Lower clamp of the policy's log standard deviation."""

LOG_STD_MAX = 2.0
"""Upper clamp of the policy's log standard deviation."""


def squashed_log_prob(
    u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, action_scale: torch.Tensor | float
) -> torch.Tensor:
    """Log-density of a = tanh(u) * action_scale + action_bias, u ~ N(mean, exp(log_std)^2), per sample.

    log pi(a|s) = sum_j [log N(u_j; mean_j, std_j^2) - log(action_scale_j * (1 - tanh(u_j)^2) + 1e-6)],
    log N(u; m, s^2) = -((u - m) / s)^2 / 2 - log s - log(2 pi) / 2.

    Args:
        u: Pre-squash sample. Shape [B, A].
        mean: Gaussian mean. Shape [B, A].
        log_std: Gaussian log standard deviation (already clamped). Shape [B, A].
        action_scale: Half the width of the action range. Shape [A] or scalar.

    Returns:
        log pi(a|s). Shape [B].
    """
    gaussian = -0.5 * ((u - mean) * torch.exp(-log_std)).pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
    # Change of variables: log |da/du| = log(action_scale * (1 - tanh(u)^2)), with 1e-6 against log(0)
    squash = torch.log(action_scale * (1.0 - torch.tanh(u).pow(2)) + 1e-6)
    return (gaussian - squash).sum(dim=-1)


def soft_value(
    q1: torch.Tensor, q2: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor | float
) -> torch.Tensor:
    """Soft state value V(s) = min(Q1, Q2)(s, a) - alpha * log pi(a|s), a ~ pi(.|s)."""
    return clipped_double_q(q1, q2) - alpha * log_prob


def temperature_loss(
    log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float
) -> torch.Tensor:
    """Temperature loss J(alpha) = -mean(log_alpha * (log pi(a|s) + target_entropy)), log pi detached.

    Its gradient in log_alpha is H - target_entropy with H = -mean log pi (the policy's entropy
    estimate): descending it raises alpha while the entropy is below target and lowers it above.
    """
    return -(log_alpha * (log_prob + target_entropy).detach()).mean()


class SquashedGaussianActor(Actor):
    """Policy pi(a|s): a = tanh(u) * action_scale + action_bias, u ~ N(mean(s), std(s)^2).

    One MLP trunk outputs [mean, log_std] (2 * num_actions); ``forward`` is the deterministic action
    tanh(mean(s)) * action_scale + action_bias (what is exported), ``sample`` a reparameterised draw.
    """

    outputs_per_action = 2  # [mean, log_std]

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        log_std_min: float = LOG_STD_MIN,
        log_std_max: float = LOG_STD_MAX,
        **actor,
    ) -> None:
        """Build DDPG's Actor with 2 * num_actions outputs (``actor``: its action_low, action_high,
        hidden_dims, activation) and the log-std clamp."""
        super().__init__(num_obs, num_actions, **actor)
        self.num_actions = int(num_actions)
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic actions tanh(mean(s)) * scale + bias: [B, num_obs] -> [B, num_actions]."""
        mean = self.mlp(obs)[..., : self.num_actions]
        return torch.tanh(mean) * self.action_scale + self.action_bias

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised actions a = tanh(mean + std * N(0, 1)) * scale + bias [B, A], log pi(a|s) [B]."""
        out = self.mlp(obs)
        mean = out[..., : self.num_actions]
        log_std = out[..., self.num_actions :].clamp(self.log_std_min, self.log_std_max)
        # u = mean + std * xi, xi ~ N(0, 1)
        u = mean + torch.exp(log_std) * torch.randn_like(mean)
        actions = torch.tanh(u) * self.action_scale + self.action_bias
        return actions, squashed_log_prob(u, mean, log_std, self.action_scale)


class Temperature(nn.Module):
    """The learned entropy temperature alpha = exp(log_alpha)."""

    def __init__(self, init_alpha: float = 0.2) -> None:
        """log_alpha = log(init_alpha)."""
        super().__init__()
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_alpha)))

    def forward(self) -> torch.Tensor:
        """alpha = exp(log_alpha), 0-d."""
        return self.log_alpha.exp()


class NoNoise:
    """SAC explores by sampling its policy: no added exploration noise (stateless, nothing saved)."""

    def reset(self, dones: torch.Tensor) -> None:
        """Nothing to reset."""

    def state_dict(self) -> dict:
        """Empty."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Nothing to load."""


class SAC(DDPG):
    """Soft Actor-Critic with twin critics, Polyak target critics and a learned temperature.

    References:
        - Haarnoja, Zhou, Abbeel, Levine. "Soft Actor-Critic: Off-Policy Maximum Entropy Deep
          Reinforcement Learning with a Stochastic Actor." ICML (2018).
        - Haarnoja et al. "Soft Actor-Critic Algorithms and Applications." arXiv:1812.05905 (2018)
          (the learned temperature).
    """

    actor: SquashedGaussianActor
    """The policy pi(a|s); its forward is the deterministic action."""

    actor_class = SquashedGaussianActor
    critic_class = TwinCritic

    critic: TwinCritic
    """The twin soft action values (Q1, Q2)."""

    def __init__(
        self,
        actor: SquashedGaussianActor,
        critic: TwinCritic,
        buffer: ReplayBuffer,
        num_envs: int,
        init_alpha: float = 0.2,
        target_entropy: float | None = None,
        learning_rate: float = 3e-4,
        betas: tuple[float, float] | list[float] = (0.9, 0.999),
        noise: dict | None = None,
        **kwargs,
    ) -> None:
        """Set up DDPG's parts (without target policy and noise) and the temperature.

        Args:
            actor: Squashed Gaussian policy network (with ``sample``).
            critic: Twin Q network (forward -> [2, B]).
            buffer: Replay buffer.
            num_envs: Number of envs stepping together.
            init_alpha: Initial temperature alpha (> 0).
            target_entropy: Entropy target of the temperature; None: -num_actions.
            learning_rate: Adam learning rate of actor, critics and temperature.
            betas: Adam's (beta1, beta2).
            noise: Must be None: SAC explores by sampling its policy.
            **kwargs: DDPG's other keyword arguments (obs_groups, gamma, tau, shaping, device).

        Raises:
            ValueError: For a noise config, a non-positive init_alpha, or an actor without ``sample``.
        """
        if noise is not None:
            raise ValueError(
                f"algorithm.noise is {noise!r}; allowed: null (SAC explores by sampling its own policy)."
            )
        if not float(init_alpha) > 0.0 or not math.isfinite(float(init_alpha)):
            raise ValueError(f"algorithm.init_alpha is {init_alpha!r}; allowed: a number > 0.")
        if not callable(getattr(actor, "sample", None)):
            raise ValueError(
                f"SAC's actor is a {type(actor).__name__}; allowed: a stochastic policy with sample()"
                " (SquashedGaussianActor)."
            )
        super().__init__(
            actor, critic, buffer, num_envs, learning_rate=learning_rate, betas=betas, noise=None, **kwargs
        )
        self.noise = NoNoise()
        # No target policy: the soft targets sample the online actor; only the critics have targets
        self.target_actor = None
        self._online_params = list(self.critic.parameters())
        self._target_params = list(self.target_critic.parameters())
        num_actions = self.actor.action_scale.numel()
        self.target_entropy = float(-num_actions if target_entropy is None else target_entropy)
        self.temperature = Temperature(float(init_alpha)).to(self.device)
        self.log_alpha = self.temperature.log_alpha
        """log alpha, the temperature's learned parameter."""
        self.temperature_optimizer = self._adam(self.temperature, learning_rate, betas)

    @property
    def alpha(self) -> torch.Tensor:
        """The current temperature exp(log_alpha), detached, 0-d."""
        return self.log_alpha.detach().exp()

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Exploration actions a ~ pi(.|s) (in the action bounds by the squashing)."""
        with torch.no_grad():
            actions, _ = self.actor.sample(self._flat_obs(obs))
        return actions

    # act_inference is DDPG's: self.actor(obs), which is the deterministic tanh(mean(s)) * scale + bias

    def update(self) -> dict[str, torch.Tensor]:
        """One twin soft-critic step, one actor step, one temperature step and a Polyak update of the critics.

        Returns:
            ``{"critic": sum of both critics' losses, "actor", "temperature": the losses, "alpha": the
            temperature used in this update}``, each a 0-d tensor.
        """
        b = self.buffer.sample()
        alpha = self.alpha
        with torch.no_grad():
            next_obs = lookahead_obs(self, b)
            # a' ~ pi(.|s'), V_{t+1} = min(Q1', Q2')(s', a') - alpha * log pi(a'|s'); V_{t+2} alike at
            # s'_{t+1} with a fresh a'_{t+1} ~ pi(.|s'_{t+1})
            next_actions, next_log_prob = self.actor.sample(next_obs)
            q1_next, q2_next = self.target_critic(next_obs, next_actions)
            next_values = soft_value(q1_next, q2_next, next_log_prob, alpha)
        critic_loss = twin_critic_step(self, b, next_values)

        # Actor loss: mean(alpha * log pi(a|s) - min(Q1, Q2)(s, a)), a ~ pi(.|s), critics' weights frozen
        self.critic.requires_grad_(False)
        actions, log_prob = self.actor.sample(b["obs"])
        q1_pi, q2_pi = self.critic(b["obs"], actions)
        actor_loss = (alpha * log_prob - clipped_double_q(q1_pi, q2_pi)).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.critic.requires_grad_(True)

        # Temperature loss: -mean(log_alpha * (log pi(a|s) + target_entropy)), log pi detached
        alpha_loss = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
        self.temperature_optimizer.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.temperature_optimizer.step()

        # Polyak on both critics: theta' <- theta' + tau * (theta - theta')
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return {
            "critic": critic_loss.detach(),
            "actor": actor_loss.detach(),
            "temperature": alpha_loss.detach(),
            "alpha": alpha,
        }

    def train_mode(self) -> None:
        """Set train mode for learnable models."""
        super().train_mode()
        self.temperature.train()

    def eval_mode(self) -> None:
        """Set evaluation mode for learnable models."""
        super().eval_mode()
        self.temperature.eval()

    def get_policy(self) -> SquashedGaussianActor:
        """The deterministic policy tanh(mean(s)) * scale + bias: the actor itself (its forward)."""
        return self.actor

    def modules(self) -> list[nn.Module]:
        """The learned networks and the temperature (the train stage checks their parameters for NaN)."""
        return [self.actor, self.critic, self.temperature]

    def optimizers(self) -> list[torch.optim.Optimizer]:
        """Actor, critic and temperature optimizers (a changed learning rate is set in all of them)."""
        return [self.actor_optimizer, self.critic_optimizer, self.temperature_optimizer]

    # save() and load() are DDPG's over these parts (load_cfg keys: actor, critic, target, temperature, optimizer)
    CHECKPOINT_PARTS: dict[str, tuple[str, ...]] = {
        "actor": ("actor",),
        "critic": ("critic",),
        "target": ("target_critic",),
        "temperature": ("temperature",),
        "optimizer": ("actor_optimizer", "critic_optimizer", "temperature_optimizer"),
        "buffer": ("buffer",),
    }
