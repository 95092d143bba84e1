"""Reward terms as data: each config term names a small pure function, a weight and its params.

    r_t = sum_k weight_k * fn_k(step, **params_k)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from envs.config import choose, require


@dataclass
class StepData:
    """What a reward term may read after one control step; every tensor is [N]."""

    heading: torch.Tensor  # goal bearing - yaw after the step, wrapped to [-pi, pi]
    distance: torch.Tensor  # distance to the goal after the step
    prev_distance: torch.Tensor  # distance to the same goal before the step
    spawn_distance: torch.Tensor  # d0: distance when this goal was spawned
    omega: torch.Tensor  # applied turn rate (rad/s)
    goal_reached: torch.Tensor  # bool
    collision: torch.Tensor  # bool
    v_max: float
    dt: float


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def progress(s: StepData) -> torch.Tensor:
    """Progress toward the goal as a fraction of the best possible: (d_{t-1} - d_t) / (v_max * dt)."""
    return (s.prev_distance - s.distance) / (s.v_max * s.dt)


def robotis_heading(s: StepData, scale: float, decimals: int, turn_gain: float) -> torch.Tensor:
    """ROBOTIS stage-2 step reward: round(scale * y(h'), decimals) * 2^(d / d0).

    y(h) = 1 - 2|h|/pi on [-pi, pi] and h' = wrap(h - omega * turn_gain); with turn_gain = pi/6 this is
    exactly ROBOTIS's score of its five turn rates (1.5, 0.75, 0, -0.75, -1.5 rad/s).
    """
    h = wrap_angle(s.heading - s.omega * turn_gain)
    y = 1.0 - 2.0 * h.abs() / math.pi
    q = 10.0**decimals
    return torch.round(scale * y * q) / q * torch.pow(2.0, s.distance / s.spawn_distance.clamp_min(1e-6))


def goal_reached(s: StepData) -> torch.Tensor:
    """1 on the step a goal is reached."""
    return s.goal_reached.to(s.distance.dtype)


def collision(s: StepData) -> torch.Tensor:
    """1 on the step the robot collides."""
    return s.collision.to(s.distance.dtype)


TERMS: dict[str, Callable[..., torch.Tensor]] = {
    "progress": progress,
    "robotis_heading": robotis_heading,
    "goal_reached": goal_reached,
    "collision": collision,
}


class Reward:
    """The weighted sum of the configured terms; also returns each term for logging."""

    def __init__(self, reward_cfg: dict[str, Any]):
        require(bool(reward_cfg.get("terms")), "env.reward.terms", reward_cfg.get("terms"), "needs >= 1 term")
        self.terms = [
            (name, choose(TERMS, f"env.reward.terms.{name}.fn", t["fn"]), float(t["weight"]), t.get("params") or {})
            for name, t in reward_cfg["terms"].items()
        ]
        self.names = tuple(name for name, *_ in self.terms)

    def __call__(self, s: StepData) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        parts = {name: weight * fn(s, **params) for name, fn, weight, params in self.terms}
        return torch.stack(list(parts.values())).sum(0), parts
