"""NavVecEnv in numpy, for the library adapters (envs/gym_env.py, envs/gym_vector.py, envs/sb3.py): the
gymnasium spaces of one env and one step's arrays, split the way gymnasium and SB3 read them.

The adapters reach the env in torch's inference mode, as rsl_rl's runner steps it (no autograd bookkeeping: a
step is ~20% faster); its state tensors then are inference tensors, so once wrapped, the env is driven through
its adapter (which hands out numpy copies only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
import torch

from envs.config import is_int, require
from envs.nav_env import NavVecEnv


def observation_space(env: NavVecEnv) -> gymnasium.spaces.Box:
    """One env's observation bounds: ranges [0, range_max], heading [-pi, pi], distance up to the arena's
    diagonal (then, with obstacle_info, the min range and its beam's index 0..beams-1)."""
    r, pi, diag = env.range_max, np.pi, 2 * np.sqrt(2) * env.world.half
    high = np.array([r] * env.beams + [pi, diag] + [r, env.beams - 1] * env.obstacle_info, np.float32)
    low = np.array([0.0] * env.beams + [-pi, 0.0] + [0.0, 0.0] * env.obstacle_info, np.float32)
    return gymnasium.spaces.Box(low, high, dtype=np.float32)


def action_space() -> gymnasium.spaces.Box:
    """One env's action: (speed, turn) in [-1, 1]^2 (NavVecEnv clips to it)."""
    return gymnasium.spaces.Box(-1.0, 1.0, (NavVecEnv.num_actions,), np.float32)


def reset(env: NavVecEnv) -> np.ndarray:
    """Reset every env (NavVecEnv.reset); their first observations [N, D]."""
    with torch.inference_mode():
        return env.reset()["policy"].cpu().numpy().copy()


@dataclass
class NumpyStep:
    """One NavVecEnv step; every array has N rows but those indexed by `ended`."""

    obs: np.ndarray
    """[N, D] what the next action is chosen from: a new episode's first observation where one ended, a new
    goal's where one respawned."""
    reward: np.ndarray  # [N] float32
    terminated: np.ndarray
    """[N] bool: a collision, or a reached goal when goals do not respawn."""
    truncated: np.ndarray  # [N] bool: the time-out (never with terminated)
    goal_reached: np.ndarray  # [N] bool
    collision: np.ndarray  # [N] bool
    ended: np.ndarray  # [K] int: the envs whose episode ended, ascending (terminated | truncated)
    final_obs: np.ndarray  # [K, D] their last observation, before the reset
    episode_return: np.ndarray  # [K] float32: their episodes' undiscounted returns
    episode_length: np.ndarray  # [K] int64: and lengths in steps


SEEDS = 2**64
"""Seeds the env's torch generator takes: [0, 2^64)."""


def check_seed(seed: Any, why: str = "") -> None:
    """A reset's seed: None or an integer in [0, 2^64), else one sentence (torch's own is an overflow traceback)."""
    require(seed is None or (is_int(seed) and 0 <= seed < SEEDS), "seed", seed,
            f"must be an integer in [0, 2^64) or None{why}")


def step(env: NavVecEnv, actions) -> NumpyStep:
    """Step every env with `actions` [N, 2] (numpy or torch) and hand the results back as numpy."""
    with torch.inference_mode():
        obs, reward, done, extras = env.step_tensors(torch.from_numpy(np.ascontiguousarray(actions, np.float32)))
    # the env computes these tensors afresh every step and never writes them again: no copies needed, but of
    # the observations, the env's own buffer (NavVecEnv.obs)
    truncated = extras["time_outs"].cpu().numpy()
    done = done.cpu().numpy()
    if "episode" in extras:  # some env ended (the env reports episodes only then); most steps end none
        ended = np.flatnonzero(done)
        terminated = done & ~truncated
        episode = extras["episode"]  # its rows follow dones.nonzero(): ascending, as `ended`
        final_obs = extras["terminal_obs"][torch.from_numpy(ended)].cpu().numpy()
        ret, length = episode["return"].cpu().numpy(), episode["length"].cpu().numpy().astype(np.int64)
    else:  # nothing ended: nothing terminated, without a numpy op (each costs ~4 us on arrays of one env)
        ended, terminated = np.zeros(0, np.int64), np.zeros(env.num_envs, bool)
        final_obs = np.zeros((0, env.num_obs), np.float32)
        ret, length = np.zeros(0, np.float32), np.zeros(0, np.int64)
    return NumpyStep(
        obs=obs.cpu().numpy().copy(), reward=reward.cpu().numpy(), terminated=terminated,
        truncated=truncated, goal_reached=extras["goal_reached"].cpu().numpy(),
        collision=extras["collision"].cpu().numpy(), ended=ended, final_obs=final_obs,
        episode_return=ret, episode_length=length,
    )
