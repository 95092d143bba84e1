"""Shaping as a layer: both runners hold each env step back until the next one is known, then shape it.

An algorithm never sees the shaping's reward term: the runner builds each env step's record (`env_step`),
`HoldBack` keeps it one step, and what leaves carries the shaped reward r~_t (``pipeline.shaping``, which needs
step t + 1) and step t + 1's look-ahead fields. The off-policy runner stores that in the algorithm's replay
buffer; the on-policy runner hands it to the algorithm's own ``process_env_step``, the last step of a rollout
being look-ahead only. A reward-level shaping therefore works for every algorithm without a line of its code.

Value-level shaping (``lyapunov_value``: the critic's estimates, not the rewards) needs the algorithm's critic;
an algorithm declares it with the class attribute ``value_shaping = True`` and then gets the run's Shaping as
its ``shaping`` argument (``pipeline.runners.train_cfg.check_support`` refuses the others before anything runs).
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict

from pipeline.shaping import Shaping, Steps

TERMINAL_OBS_GROUP = "policy"
"""The observation group the env's ``extras["terminal_obs"]`` holds (NavVecEnv's only group)."""

_SHAPED_FIELDS = ("rewards", "dones", "absorbing", "obs", "next_obs")


def env_step(
    obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor, rewards: torch.Tensor,
    dones: torch.Tensor, extras: dict[str, Any],
) -> dict[str, torch.Tensor]:
    """One env step as the shaping and the algorithms read it.

    Args:
        obs: s_t, the flat observation the action was taken in. [N, D]
        actions: a_t. [N, A]
        next_obs: the flat observation env.step returned (after any auto-reset). [N, D]
        rewards, dones: env.step's. [N]
        extras: env.step's (time_outs, goal_reached, terminal_obs).

    Returns:
        obs, actions, rewards (r_t, a copy), dones (d_t), terminated (collision: d_t and not a time-out),
        absorbing (b_t: terminated or goal reached), time_outs, and next_obs (s'_t: the pre-reset
        observation where the episode ended, the returned one elsewhere; after a goal respawn the episode goes
        on from the new goal).
    """
    dones = dones.bool()
    no_flags = torch.zeros_like(dones)
    time_outs = torch.as_tensor(extras.get("time_outs", no_flags)).to(dones.device).bool()
    goal_reached = torch.as_tensor(extras.get("goal_reached", no_flags)).to(dones.device).bool()
    terminated = dones & ~time_outs
    terminal_obs = extras.get("terminal_obs", next_obs).to(next_obs.device)
    return {
        "obs": obs,
        "actions": actions,
        "rewards": rewards.to(torch.float32, copy=True),
        "dones": dones.float(),
        "terminated": terminated.float(),
        "absorbing": (terminated | goal_reached).float(),
        "time_outs": time_outs,
        "next_obs": torch.where(dones.unsqueeze(-1), terminal_obs, next_obs),
    }


def flat_obs(obs: TensorDict, groups: list[str]) -> torch.Tensor:
    """The network input: the observation groups `groups` concatenated."""
    return torch.cat([obs[group] for group in groups], dim=-1)


class HoldBack:
    """A one-step delay line between env and algorithm that shapes what leaves it.

    ``push(step, carry)`` keeps step t and returns step t - 1, now shaped, with whatever the caller carried
    along with it (the on-policy runner: the algorithm's transition). `drop` ends a sequence: the step still
    held is look-ahead only.
    """

    def __init__(self, shaping: Shaping) -> None:
        self.shaping = shaping
        self.pending: tuple[dict[str, torch.Tensor], Any] | None = None

    def push(self, step: dict[str, torch.Tensor], carry: Any = None) -> tuple[dict[str, torch.Tensor], Any] | None:
        """Hold `step` back; return the previous step shaped (None for the first), and its carry.

        The returned step is the previous record with ``rewards`` = r~_t, ``raw_rewards`` = r_t, and the
        look-ahead of step t + 1: ``next_dones`` = d_{t+1} and ``next_next_obs`` = s'_{t+1}.
        """
        out = None
        if self.pending is not None:
            prev, prev_carry = self.pending
            steps = Steps(**{k: torch.stack((prev[k], step[k])) for k in _SHAPED_FIELDS})
            shaped = {**prev, "rewards": self.shaping.rewards(steps)[0], "raw_rewards": prev["rewards"],
                      "next_dones": step["dones"], "next_next_obs": step["next_obs"]}
            out = (shaped, prev_carry)
        self.pending = (step, carry)
        return out

    def drop(self) -> tuple[dict[str, torch.Tensor], Any]:
        """Forget the step held back and return it (a rollout's last step: its look-ahead only)."""
        if self.pending is None:
            raise RuntimeError("HoldBack.drop() with no step held back.")
        pending, self.pending = self.pending, None
        return pending

    def state(self) -> dict[str, torch.Tensor] | None:
        """The step held back, without its carry (a checkpoint between two off-policy chunks holds one)."""
        return None if self.pending is None else dict(self.pending[0])

    def restore(self, state: dict[str, torch.Tensor] | None) -> None:
        self.pending = None if state is None else (dict(state), None)
