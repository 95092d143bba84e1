"""NavVecEnv as a gymnasium VectorEnv, for CleanRL-style loops over N envs in one batched step:

    venv = gymnasium.make_vec("lyapnav/TurtleBot3Stage2-v0", num_envs=16, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)                                        # [16, 26] float32
    obs, rew, terminated, truncated, infos = venv.step(venv.action_space.sample())

Same-step autoreset (AutoresetMode.SAME_STEP), as NavVecEnv resets: where an episode ends, `obs` is the new
episode's first observation and the last one is infos["final_obs"][i] (masked by infos["_final_obs"]), with that
step's info in infos["final_info"]. The infos are those of gymnasium's SyncVectorEnv in that mode over the gym env
(envs/gym_env.py): "goal_reached" and "collision" per env, each with its "_" mask.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from omegaconf import DictConfig

import envs
from envs import numpy_io
from envs.config import load_env_cfg
from envs.nav_env import NavVecEnv
from envs.numpy_io import check_seed


class NavVectorEnv(gymnasium.vector.VectorEnv):
    """gymnasium's VectorEnv over one NavVecEnv: its N envs in one step, auto-reset in the same step."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, env: NavVecEnv):
        self.env = env
        self.num_envs = env.num_envs
        self.single_observation_space = numpy_io.observation_space(env)
        self.single_action_space = numpy_io.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Every env to the spawn and the first goal; `seed` (an int: the N envs share one generator,
        NavVecEnv.gen) reseeds it first."""
        check_seed(seed, f" (the {self.num_envs} envs share one generator)")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
            self.env.gen.manual_seed(seed)
        return numpy_io.reset(self.env), {}

    def step(self, actions):
        s = numpy_io.step(self.env, actions)
        ended = np.zeros(self.num_envs, bool)
        ended[s.ended] = True
        step_info = {"goal_reached": s.goal_reached, "collision": s.collision}
        # gymnasium's layout: an ended env's step info goes to final_info, its reset's (none) to the top level
        infos: dict[str, Any] = {}
        if not ended.all():
            infos = _masked(step_info, ~ended)
        if len(s.ended):
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_obs[s.ended] = list(s.final_obs)
            infos.update(final_obs=final_obs, _final_obs=ended, final_info=_masked(step_info, ended),
                         _final_info=ended.copy())
        # rewards in float64, as gymnasium's own vector envs give them
        return s.obs, s.reward.astype(np.float64), s.terminated, s.truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close()


def _masked(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """Each [N] array of `info` where `mask`, zero elsewhere, with its "_key" mask (gymnasium's vector infos)."""
    out: dict[str, np.ndarray] = {}
    for key, value in info.items():
        out[key], out[f"_{key}"] = np.where(mask, value, np.zeros_like(value)), mask.copy()
    return out


def make_vector_env(
    num_envs: int = 1,
    cfg: DictConfig | dict[str, Any] | None = None,
    env: str = "turtlebot3_stage2",
    reward: str = "progress",
    backend: str = "batched",
    seed: int = 0,
    compile: bool = False,
) -> NavVectorEnv:
    """`gymnasium.make_vec`'s vector entry point: `envs.make(cfg, num_envs, backend, seed, compile=compile)`, the
    config conf/env/<env>.yaml with reward <reward> when `cfg` is None (the gym env's keywords)."""
    cfg = cfg if cfg is not None else load_env_cfg(env, reward)
    return NavVectorEnv(envs.make(cfg, num_envs, backend, seed, compile=compile))
