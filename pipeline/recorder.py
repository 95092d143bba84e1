"""A VecEnv wrapper that records every finished episode, for both algorithms alike."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

COLUMNS = ("episode", "env_steps", "return", "length", "goals", "collision", "wall_time")


@dataclass
class EpisodeLog:
    """Rows of episodes.csv: episode, env_steps, return, length, goals, collision, wall_time."""

    rows: list[tuple] = field(default_factory=list)
    env_steps: int = 0
    wall_time: float = 0.0  # seconds of training before this process (a resumed run)

    @property
    def episodes(self) -> int:
        return len(self.rows)


def moving_average(rows: list[tuple], i: int, column: str = "return", window: int = 20) -> float:
    """Mean of `column` over episodes i - window + 1 .. i (fewer at the start)."""
    c = COLUMNS.index(column)
    tail = rows[max(0, i - window + 1) : i + 1]
    return sum(r[c] for r in tail) / len(tail)


def final_figures(rows: list[tuple], window: int = 100) -> dict[str, float]:
    """The last `window` episodes' mean return, goals per episode and collision rate (what runs sort by)."""
    tail = rows[-window:]
    mean = lambda column: sum(r[COLUMNS.index(column)] for r in tail) / max(len(tail), 1)  # noqa: E731
    return {f"final_return_mean{window}": mean("return"), f"final_goals_mean{window}": mean("goals"),
            f"final_collision_rate{window}": mean("collision")}


class PassThrough(VecEnv):
    """A VecEnv wrapper that passes everything through to `env` (subclasses add to `step`)."""

    def __init__(self, env: VecEnv):
        self.env = env
        self.num_envs, self.num_actions, self.device, self.cfg = env.num_envs, env.num_actions, env.device, env.cfg
        self.max_episode_length = env.max_episode_length

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_length_buf = value

    def get_observations(self) -> TensorDict:
        return self.env.get_observations()

    def step(self, actions: torch.Tensor):
        return self.env.step(actions)


class EpisodeRecorder(PassThrough):
    """Passes everything through to `env`; appends one row per finished episode to `log`.

    The raw (unshaped) environment return is recorded: shaping changes what the learner sees, not
    what the task pays, so curves of every shaping variant compare on one scale.
    """

    def __init__(self, env: VecEnv, log: EpisodeLog):
        super().__init__(env)
        self.log = log
        self._t0 = time.perf_counter()

    def step(self, actions: torch.Tensor):
        obs, rewards, dones, extras = self.env.step(actions)
        self.log.env_steps += self.num_envs
        if bool(dones.any()):
            ep = extras["episode"]
            wall = self.log.wall_time + time.perf_counter() - self._t0
            # the env's totals of the episodes that ended, in the order of dones.nonzero()
            for j in range(len(ep["return"])):
                self.log.rows.append((
                    self.log.episodes, self.log.env_steps, float(ep["return"][j]), int(ep["length"][j]),
                    int(ep["goals"][j]), int(ep["collision"][j]), round(wall, 3),
                ))
        return obs, rewards, dones, extras
