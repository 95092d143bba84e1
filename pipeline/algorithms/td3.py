"""TD3 (Fujimoto et al. 2018) beside DDPG: twin critics, target policy smoothing, delayed policy updates.

Run it through ``pipeline.runners.OffPolicyRunner`` with ``class_name: pipeline.algorithms.td3:TD3``
(``conf/algo/td3.yaml``). It is a ``DDPG`` subclass and keeps DDPG's replay buffer, its replay of the
runner's held-back, shaped transitions, its warm-up, its Gaussian exploration noise and its speed habits;
only the critic and the update differ. The update, per sampled batch:

    a~' = clip(mu'(s') + action_scale * clip(eps, -c, c), low, high),  eps ~ N(0, sigma^2)
    V_{t+1} = min(Q1', Q2')(s', a~')                       (clipped double Q)
    y = r~_t + gamma * (1 - terminated_t) * L_{t+1},       critic loss sum_i mean (L^i_t - y)^2

with L^i_t = Q_i(s_t, a_t) and L_{t+1} = V_{t+1}, or both Lyapunov-shaped for ``lyapunov_value`` (which
also needs V_{t+2} = min(Q1', Q2')(s'_{t+1}, a~'_{t+1}) from the buffer's ``next_next_obs``). Every
``policy_delay``-th call also steps the actor on -mean Q1(s, mu(s)) (critic weights frozen) and moves
all targets by Polyak averaging.

Loss reporting: ``update()`` returns ``{"critic", "actor"}`` on every call; on calls without an actor
step "actor" is the loss of the most recent actor step. The actor steps on calls 1, 1 + d, 1 + 2d, ...
(1-based, d = ``policy_delay``), so even the first call has a real actor loss to report.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from pipeline.algorithms.ddpg import DDPG, Actor, Critic, ReplayBuffer
from pipeline.shaping import Shaping


class TwinCritic(nn.Module):
    """Two independent action values (Q1, Q2), each a DDPG ``Critic``, evaluated together."""

    def __init__(self, num_obs: int, num_actions: int, **network) -> None:
        """Build Q1 and Q2 with one architecture (``network``: Critic's) and independent initial weights."""
        super().__init__()
        self.q1 = Critic(num_obs, num_actions, **network)
        self.q2 = Critic(num_obs, num_actions, **network)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Both Q values stacked: [2, B] for observations [B, num_obs] and actions [B, num_actions]."""
        return torch.stack((self.q1(obs, actions), self.q2(obs, actions)))


def smoothed_target_actions(
    mu: torch.Tensor,
    eps: torch.Tensor,
    noise_clip: float,
    action_scale: torch.Tensor | float,
    low: torch.Tensor | float,
    high: torch.Tensor | float,
) -> torch.Tensor:
    """Target policy smoothing: a~ = clip(mu + action_scale * clip(eps, -noise_clip, noise_clip), low, high).

    Args:
        mu: Target policy actions mu'(s'). Shape [B, A].
        eps: Noise in units of action_scale, eps ~ N(0, sigma^2). Shape [B, A].
        noise_clip: c, the noise bound (in units of action_scale).
        action_scale: Half the width of the action range. Shape [A] or scalar.
        low: Lower action bound. Shape [A] or scalar.
        high: Upper action bound. Shape [A] or scalar.
    """
    return (mu + action_scale * eps.clamp(-noise_clip, noise_clip)).clamp(low, high)


def clipped_double_q(q1: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """Clipped double-Q value V = min(Q1, Q2), elementwise."""
    return torch.minimum(q1, q2)


def td_target(
    rewards: torch.Tensor, terminated: torch.Tensor, next_values: torch.Tensor, gamma: float
) -> torch.Tensor:
    """One-step TD target y = r + gamma * (1 - terminated) * V_next (time-outs bootstrap: not terminated)."""
    return rewards + gamma * (1.0 - terminated) * next_values


def twin_critic_loss(
    shaping: Shaping,
    q: torch.Tensor,
    next_values: torch.Tensor,
    next_next_values: torch.Tensor,
    dones: torch.Tensor,
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Sum over both critics of mean (L^i_t - y)^2, y = r~ + gamma * (1 - terminated) * L_{t+1}.

    ``(L^i_t, L_{t+1}) = shaping.values(Q_i(s_t, a_t), V_{t+1}, V_{t+2})`` per critic i, exactly as DDPG
    shapes (Q, Q', Q'') (L_t = V_t, L_{t+1} = V_{t+1} unless the shaping shapes values).

    Args:
        shaping: The algorithm's shaping.
        q: Online Q_i(s_t, a_t), with grad. Shape [2, B].
        next_values: V_{t+1}, the (clipped double-Q or soft) value of s'_t, no grad. Shape [B].
        next_next_values: V_{t+2}, the same for s'_{t+1} (read only by value shapings). Shape [B].
        dones: The buffer's [d_t, d_t or d_{t+1}] masks of L_t and L_{t+1}. Shape [B, 2].
        rewards: r~_t, shaped rewards. Shape [B].
        terminated: 1 on collision. Shape [B].
        gamma: Discount factor.
    """
    # values[time, critic, batch]: (Q_i, V_{t+1}, V_{t+2}) for i = 1, 2; dones[time, 1, batch] broadcasts
    values = torch.stack((q, next_values.expand_as(q), next_next_values.expand_as(q)))
    shaped_q, shaped_next = shaping.values(values, dones.T.unsqueeze(1))
    # y = r~_t + gamma * (1 - terminated_t) * L_{t+1} (the same for both critics)
    target = td_target(rewards, terminated, shaped_next, gamma)
    return (shaped_q - target).pow(2).mean(dim=-1).sum()


def lookahead_obs(alg: DDPG, b: dict[str, torch.Tensor]) -> torch.Tensor:
    """s'_t, with s'_{t+1} stacked below it when the shaping shapes values (it reads V_{t+2})."""
    return torch.cat((b["next_obs"], b["next_next_obs"])) if alg.shaping.shapes_values else b["next_obs"]


def twin_critic_step(alg: DDPG, b: dict[str, torch.Tensor], values: torch.Tensor) -> torch.Tensor:
    """One optimizer step of the twin critics toward the (shaped) TD target; the loss.

    `values` holds V_{t+1} for the batch, and below it V_{t+2} when the shaping shapes values (see
    `lookahead_obs`); TD3 and SAC differ only in how they compute them.
    """
    next_values, next_next_values = values.chunk(2) if alg.shaping.shapes_values else (values, values)
    q = alg.critic(b["obs"], b["actions"])
    loss = twin_critic_loss(alg.shaping, q, next_values, next_next_values, b["dones"], b["rewards"],
                            b["terminated"], alg.gamma)
    alg.critic_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    alg.critic_optimizer.step()
    return loss


class TD3(DDPG):
    """Twin Delayed DDPG: clipped double-Q targets, target policy smoothing, delayed actor and targets.

    Reference:
        - Fujimoto, van Hoof, Meger. "Addressing Function Approximation Error in Actor-Critic Methods."
          ICML (2018).
    """

    actor: Actor
    """The policy mu(s)."""

    critic: TwinCritic
    """The twin action values (Q1, Q2)."""

    critic_class = TwinCritic

    def __init__(
        self,
        actor: Actor,
        critic: TwinCritic,
        buffer: ReplayBuffer,
        num_envs: int,
        policy_delay: int = 2,
        target_noise: float = 0.2,
        noise_clip: float = 0.5,
        **kwargs,
    ) -> None:
        """Set up DDPG's parts with a twin critic.

        Args:
            actor: Policy network.
            critic: Twin Q network (forward -> [2, B], with ``q1`` for the actor loss).
            buffer: Replay buffer.
            num_envs: Number of envs stepping together.
            policy_delay: d, critic updates per actor and target update (paper: 2).
            target_noise: sigma of the target policy smoothing noise, in units of action_scale (paper: 0.2).
            noise_clip: c, the bound of that noise, in units of action_scale (paper: 0.5).
            **kwargs: DDPG's keyword arguments (obs_groups, gamma, tau, learning_rate, betas, noise,
                shaping, device).

        Raises:
            ValueError: For a policy_delay below 1 or a negative target_noise or noise_clip.
        """
        if int(policy_delay) != policy_delay or policy_delay < 1:
            raise ValueError(f"algorithm.policy_delay is {policy_delay!r}; allowed: an integer >= 1.")
        for key, value in (("target_noise", target_noise), ("noise_clip", noise_clip)):
            if not float(value) >= 0.0:
                raise ValueError(f"algorithm.{key} is {value!r}; allowed: a number >= 0.")
        if not isinstance(getattr(critic, "q1", None), nn.Module):
            raise ValueError(
                f"TD3's critic is a {type(critic).__name__}; allowed: a twin critic (TwinCritic) with q1."
            )
        super().__init__(actor, critic, buffer, num_envs, **kwargs)
        self.policy_delay = int(policy_delay)
        self.target_noise = float(target_noise)
        self.noise_clip = float(noise_clip)
        self.num_critic_updates = 0
        """Calls of update() so far (the actor steps where this is a multiple of policy_delay)."""
        self._actor_loss = torch.zeros((), device=self.device)

    def update(self) -> dict[str, torch.Tensor]:
        """One twin-critic step; every policy_delay-th call also an actor step and a Polyak update.

        Returns:
            ``{"critic": sum of both critics' losses, "actor": the most recent actor step's loss}`` (0-d).
        """
        b = self.buffer.sample()
        with torch.no_grad():
            next_obs = lookahead_obs(self, b)
            # a~' = clip(mu'(s') + scale * clip(eps, -c, c), low, high), eps ~ N(0, sigma^2)
            mu = self.target_actor(next_obs)
            eps = self.target_noise * torch.randn_like(mu)
            next_actions = smoothed_target_actions(
                mu, eps, self.noise_clip, self.actor.action_scale, self._action_low, self._action_high
            )
            # V_{t+1} = min(Q1', Q2')(s', a~') (and V_{t+2} at s'_{t+1} for value shapings)
            q1_next, q2_next = self.target_critic(next_obs, next_actions)
            next_values = clipped_double_q(q1_next, q2_next)
        critic_loss = twin_critic_step(self, b, next_values)

        if self.num_critic_updates % self.policy_delay == 0:
            # Actor loss: -mean Q1(s, mu(s)), with the critics' weights frozen
            self.critic.requires_grad_(False)
            actor_loss = -self.critic.q1(b["obs"], self.actor(b["obs"])).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            self.critic.requires_grad_(True)
            self._actor_loss = actor_loss.detach()
            # Polyak on actor and both critics: theta' <- theta' + tau * (theta - theta')
            with torch.no_grad():
                torch._foreach_lerp_(self._target_params, self._online_params, self.tau)
        self.num_critic_updates += 1
        return {"critic": critic_loss.detach(), "actor": self._actor_loss}

    def save(self) -> dict:
        """DDPG's dict (actor, twin critic, targets, optimizers, noise) and the update counter."""
        saved = super().save()
        saved["num_critic_updates"] = self.num_critic_updates
        saved["last_actor_loss"] = self._actor_loss.detach().cpu().clone()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        """DDPG's load; the update counter (the delay's phase) comes with the ``iteration`` counters."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        if load_iteration:
            self.num_critic_updates = int(loaded_dict["num_critic_updates"])
            self._actor_loss = loaded_dict["last_actor_loss"].to(self.device).clone()
        return load_iteration

    # modules() and optimizers() are DDPG's: [actor, critic] and their two optimizers; the twin critic
    # (both Q networks) is ``self.critic``.
