"""Reward and value shaping, chosen by name (``conf/shaping/*.yaml``).

Every shaping sees one step of look-ahead: its inputs hold T + 1 consecutive steps per env and it
returns T shaped steps. The runners hold each step back until its successor is known
(``pipeline.runners.holdback``; the on-policy runner uses the last env step of a rollout as look-ahead
only), so no shaped number is estimated: every one is exact, for every algorithm. A shaping's reward
term is the runner's; its value term needs the algorithm's critic (a critic hook, ``value_shaping``).

Adding a shaping is one entry of ``SHAPINGS`` and one ``conf/shaping/<name>.yaml``.

Shapings, with r_t the env reward, d_t = 1 where the episode ended at step t (collision or time-out):

- ``none``: r~_t = r_t (the baseline).
- ``lyapunov`` (the paper's Eq. 3 as the authors' poster applies it):
  r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t).
- ``lyapunov_value`` (the paper's Eqs. 4-5: Eq. 3 applied to the critic's estimates instead of the
  rewards): rewards are left alone and the critic's value V_t is replaced, in the TD error, advantage
  and TD target, by L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t).
- ``potential`` (Ng et al. 1999, Phi(s) = -scale * distance to goal):
  r~_t = r_t + gamma * (1 - b_t) * Phi(s'_t) - Phi(s_t), with s'_t the state before any reset and
  b_t = 1 where s'_t is absorbing for the current goal: a collision, or a reached goal (ROBOTIS then
  respawns the goal, so Phi(s'_t) would be measured to the new goal). Time-outs are not absorbing:
  s'_t is the pre-reset observation, so the shaping stays exact across truncation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from envs.config import is_int, is_real


@dataclass
class Steps:
    """T + 1 consecutive env steps for N envs, the input of a shaping.

    Attributes:
        rewards: r_t, env rewards. Shape [T + 1, N].
        dones: d_t, 1 where the episode ended at step t (terminated or timed out). Shape [T + 1, N].
        absorbing: b_t, 1 where s'_t ends the current goal (collision or goal reached). Shape [T + 1, N].
        obs: s_t, observations the actions were taken in. Shape [T + 1, N, D].
        next_obs: s'_t, observations after the step, before any auto-reset. Shape [T + 1, N, D].
    """

    rewards: torch.Tensor
    dones: torch.Tensor
    absorbing: torch.Tensor
    obs: torch.Tensor
    next_obs: torch.Tensor


def lyapunov(rewards: torch.Tensor, dones: torch.Tensor, gamma: float, eta: float) -> torch.Tensor:
    """Lyapunov reward shaping (Eq. 3 of Zhang & Bailey 2020, as the authors' poster applies it).

    Args:
        rewards: r_t for t = 0..T-1. Shape [T, N].
        dones: d_t for t = 0..T-2; rows from T-1 on are not used. Shape [T - 1 or more, N].
        gamma: Discount factor.
        eta: Shaping weight in [0, 1].

    Returns:
        r~_t for t = 0..T-2 (the last step has no r_{t+1} yet). Shape [T - 1, N].
    """
    not_done = 1.0 - dones[: rewards.shape[0] - 1].float()
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t)
    return rewards[:-1] + eta * (gamma * rewards[1:] * not_done - rewards[:-1])


def lyapunov_value(values: torch.Tensor, dones: torch.Tensor, gamma: float, eta: float) -> torch.Tensor:
    """Lyapunov shaping of the critic's estimates (Eq. 3 with R replaced by V, read into Eqs. 4-5).

    ``lyapunov`` with the rewards r_t replaced by the values V_t (``values``, shape [T, N]; ``dones``,
    ``gamma`` and ``eta`` as there): returns L_t for t = 0..T-2, shape [T - 1, N].
    """
    # L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t)
    return lyapunov(values, dones, gamma, eta)


def potential(
    obs: torch.Tensor,
    next_obs: torch.Tensor,
    absorbing: torch.Tensor,
    gamma: float,
    scale: float,
    distance_index: int,
) -> torch.Tensor:
    """Potential-based shaping term F of Ng et al. (1999) with Phi(s) = -scale * distance to goal.

    Args:
        obs: s_t. Shape [T, N, D].
        next_obs: s'_t, before any auto-reset. Shape [T, N, D].
        absorbing: b_t, 1 where s'_t is absorbing (collision or goal reached). Shape [T, N].
        gamma: Discount factor.
        scale: Potential per metre of distance to goal.
        distance_index: Index of the distance to goal in the observation.

    Returns:
        F_t for t = 0..T-1. Shape [T, N].
    """
    # Phi(s) = -scale * distance_to_goal(s)
    phi = -scale * obs[..., distance_index]
    next_phi = -scale * next_obs[..., distance_index]
    # F_t = gamma * (1 - b_t) * Phi(s'_t) - Phi(s_t)
    return gamma * (1.0 - absorbing.float()) * next_phi - phi


def _no_rewards(steps: Steps, gamma: float, params: dict) -> torch.Tensor:
    # r~_t = r_t
    return steps.rewards[:-1]


def _lyapunov_rewards(steps: Steps, gamma: float, params: dict) -> torch.Tensor:
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t)
    return lyapunov(steps.rewards, steps.dones, gamma, params["eta"])


def _potential_rewards(steps: Steps, gamma: float, params: dict) -> torch.Tensor:
    # r~_t = r_t + gamma * (1 - b_t) * Phi(s'_t) - Phi(s_t)
    shaping = potential(
        steps.obs[:-1],
        steps.next_obs[:-1],
        steps.absorbing[:-1],
        gamma,
        params["scale"],
        params["distance_index"],
    )
    return steps.rewards[:-1] + shaping


def _no_values(values: torch.Tensor, dones: torch.Tensor, gamma: float, params: dict) -> torch.Tensor:
    # L_t = V_t
    return values[:-1]


def _lyapunov_values(values: torch.Tensor, dones: torch.Tensor, gamma: float, params: dict) -> torch.Tensor:
    # L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t)
    return lyapunov_value(values, dones, gamma, params["eta"])


RewardFn = Callable[[Steps, float, dict], torch.Tensor]
ValueFn = Callable[[torch.Tensor, torch.Tensor, float, dict], torch.Tensor]

SHAPINGS: dict[str, tuple[RewardFn, ValueFn, tuple[str, ...]]] = {
    # name: (reward shaping, value shaping, parameters)
    "none": (_no_rewards, _no_values, ()),
    "lyapunov": (_lyapunov_rewards, _no_values, ("eta",)),
    "lyapunov_value": (_no_rewards, _lyapunov_values, ("eta",)),
    "potential": (_potential_rewards, _no_values, ("scale", "distance_index")),
}
"""Shapings by name: the reward term, the value term and the parameter keys each one takes."""

def reward_level() -> list[str]:
    """The shapings that leave the critic's estimates alone (any algorithm takes them)."""
    return [name for name, (_, value_fn, _) in SHAPINGS.items() if value_fn is _no_values]


STRENGTHS = {"eta": 0.0, "scale": 0.0}
"""Each strength parameter and its value that shapes nothing: ``none`` is ``lyapunov`` at eta = 0 and
``potential`` at scale = 0."""


def tracked_params(cfg: dict) -> dict:
    """A shaping config with every strength parameter present (0 where the shaping has none).

    What MLflow logs: every run then has shaping.eta and shaping.scale, so a sort, a diff or a
    parallel-coordinates axis over eta covers the ``none`` runs too (at 0) instead of leaving them out.
    """
    return {**STRENGTHS, **cfg}


class Shaping:
    """A shaping chosen by name from a config dict, bound to the algorithm's discount factor.

    Both methods take T + 1 steps and return T shaped steps (see the module docstring).
    """

    def __init__(self, cfg: dict | None, gamma: float) -> None:
        """Validate the config and look the shaping up.

        Args:
            cfg: ``{"name": ..., <params>}`` (a dict or conf/shaping/<name>.yaml as composed), e.g.
                ``{"name": "lyapunov", "eta": 0.4}``. None means ``none``.
            gamma: Discount factor of the algorithm.

        Raises:
            ValueError: For an unknown name, a missing or unknown parameter, or eta outside [0, 1].
        """
        params = dict(cfg or {"name": "none"})
        name = params.pop("name", None)
        if name not in SHAPINGS:
            raise ValueError(f"shaping.name is {name!r}; allowed: {', '.join(SHAPINGS)}.")
        self._reward_fn, self._value_fn, keys = SHAPINGS[name]
        missing, unknown = set(keys) - set(params), set(params) - set(keys)
        if missing or unknown:
            raise ValueError(
                f"shaping {name!r} takes the parameters {list(keys)}; got {sorted(params)}"
                f" (missing {sorted(missing)}, unknown {sorted(unknown)})."
            )
        if "eta" in params and not (is_real(params["eta"]) and 0.0 <= params["eta"] <= 1.0):
            raise ValueError(f"shaping.eta is {params['eta']!r}; allowed: a number in [0, 1].")
        if "scale" in params and not is_real(params["scale"]):
            raise ValueError(f"shaping.scale is {params['scale']!r}; allowed: a finite number.")
        if "distance_index" in params and not (is_int(params["distance_index"]) and params["distance_index"] >= 0):
            raise ValueError(f"shaping.distance_index is {params['distance_index']!r}; allowed: an integer >= 0.")
        self.name: str = name
        self.params: dict = params
        self.gamma: float = gamma
        self.shapes_values: bool = self._value_fn is not _no_values
        """Whether the critic's estimates are shaped (the algorithm then needs V_{t+2} for the TD target)."""

    def rewards(self, steps: Steps) -> torch.Tensor:
        """Shaped rewards r~_t for t = 0..T-1 from T + 1 steps. Shape [T, N]."""
        return self._reward_fn(steps, self.gamma, self.params)

    def values(self, values: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        """Shaped critic estimates L_t for t = 0..T-1 from V_0..V_T and d_0..d_{T-1}. Shape [T, N]."""
        return self._value_fn(values, dones, self.gamma, self.params)

    def __deepcopy__(self, memo: dict) -> Shaping:
        """The same object: a Shaping never changes, so the copies of a train cfg that carry it (rsl_rl's
        ``resolve_class``) share the run's one Shaping."""
        return self

    def __repr__(self) -> str:
        """Name and parameters."""
        return f"Shaping({self.name!r}, {self.params}, gamma={self.gamma})"
