"""A tiny deterministic VecEnv with the contract of ``envs.make`` (26-d obs, 2 actions, auto-reset)."""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from pipeline.recorder import PassThrough


class DummyVecEnv(VecEnv):
    """Deterministic env: obs and rewards are fixed functions of the episode step and the action.

    Per env i and episode step t (1 after the first step): reward r = 1 - (a0 - 0.5)^2 - a1^2 + 0.1 * t.
    Env ``goal_env`` reaches a goal at t = ``goal_step`` (r += 2, distance to goal jumps up by 0.5);
    env ``collision_env`` collides at t = ``collision_step`` (r = -1, episode ends, not a time-out);
    every episode times out at t = ``max_episode_length``. Obs: 24 "ranges" 0.5 + 0.1 i + 0.01 t,
    heading 0.1 t, distance 1.5 - 0.1 t + 0.5 * goals. ``terminal_obs`` is the observation before any
    reset or goal respawn.
    """

    num_obs = 26

    def __init__(
        self,
        num_envs: int = 4,
        max_episode_length: int = 6,
        collision_env: int | None = 0,
        collision_step: int = 3,
        goal_env: int | None = 1,
        goal_step: int = 2,
        device: str = "cpu",
    ) -> None:
        """Set up the envs, all at episode step 0."""
        self.num_envs = num_envs
        self.num_actions = 2
        self.max_episode_length = max_episode_length
        self.device = device
        self.cfg = {"name": "dummy"}
        self.collision_env, self.collision_step = collision_env, collision_step
        self.goal_env, self.goal_step = goal_env, goal_step
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)
        self._goals = torch.zeros(num_envs, device=device)
        self._return = torch.zeros(num_envs, device=device)
        self._env_ids = torch.arange(num_envs, device=device)

    def _obs(self) -> torch.Tensor:
        t = self.episode_length_buf.float()
        obs = torch.empty(self.num_envs, self.num_obs, device=self.device)
        obs[:, :24] = 0.5 + 0.1 * self._env_ids[:, None] + 0.01 * t[:, None]
        obs[:, 24] = 0.1 * t
        obs[:, 25] = 1.5 - 0.1 * t + 0.5 * self._goals
        return obs

    def get_observations(self) -> TensorDict:
        """Current observations in the group "policy"."""
        return TensorDict({"policy": self._obs()}, batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Advance every env one step, auto-resetting finished episodes."""
        a = actions.clamp(-1.0, 1.0)
        self.episode_length_buf += 1
        t = self.episode_length_buf
        rewards = 1.0 - (a[:, 0] - 0.5) ** 2 - a[:, 1] ** 2 + 0.1 * t.float()
        no = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        goal = (self._env_ids == self.goal_env) & (t == self.goal_step) if self.goal_env is not None else no
        collision = (
            (self._env_ids == self.collision_env) & (t == self.collision_step)
            if self.collision_env is not None
            else no
        )
        rewards = torch.where(goal, rewards + 2.0, rewards)
        rewards = torch.where(collision, torch.full_like(rewards, -1.0), rewards)
        time_outs = (t >= self.max_episode_length) & ~collision
        dones = collision | time_outs
        # Before any reset or goal respawn (as envs.NavVecEnv: on a goal step it still shows the old goal)
        terminal_obs = self._obs()
        self._goals += goal.float()
        self._return += rewards
        ended = dones.nonzero().squeeze(1)
        # as envs.NavVecEnv: the totals of the episodes that end here only, in the order of dones.nonzero()
        episode = {
            "return": self._return[ended].clone(),
            "length": t[ended].float(),
            "goals": self._goals[ended].clone(),
            "collision": collision[ended].float(),
        }
        # Auto-reset finished envs
        self.episode_length_buf[dones] = 0
        self._goals[dones] = 0.0
        self._return[dones] = 0.0
        extras = {
            "time_outs": time_outs,
            "log": {"dummy/mean_step": t.float().mean()},
            "goal_reached": goal,
            "collision": collision,
            "terminal_obs": terminal_obs,
        }
        if len(ended):
            extras["episode"] = episode
        return self.get_observations(), rewards, dones, extras


class Taped(PassThrough):
    """Passes a VecEnv through and keeps every step it returned: what a runner was given, to check what it stored."""

    def __init__(self, env: VecEnv) -> None:
        super().__init__(env)
        self.steps = []

    def step(self, actions: torch.Tensor):
        out = self.env.step(actions)
        self.steps.append(out)
        return out

    def record(self) -> dict[str, torch.Tensor]:
        """The steps so far, stacked [T, N, ...]: returned obs, rewards, dones, time-outs and terminal obs."""
        return {
            "obs": torch.stack([obs["policy"] for obs, _, _, _ in self.steps]),
            "rewards": torch.stack([r for _, r, _, _ in self.steps]),
            "dones": torch.stack([d.float() for _, _, d, _ in self.steps]),
            "time_outs": torch.stack([x["time_outs"].float() for _, _, _, x in self.steps]),
            "terminal_obs": torch.stack([x["terminal_obs"] for _, _, _, x in self.steps]),
        }
