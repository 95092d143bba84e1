"""One env as a gymnasium.Env, for CleanRL-style single-env loops: `gymnasium.make("lyapnav/TurtleBot3Stage2-v0")`.

It steps `envs.make(cfg, 1, backend)`, the one task core, so its episodes are that VecEnv's step for step.
`gymnasium.make(..., compile=True)` runs that core's step compiled (envs/step_kernel.py): 7-10x the steps/s, the
same episodes to float32 rounding (benchmarks/compiled_step.py measures both). For
many envs at once use the adapters over the same core at any N: `gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")` (envs/gym_vector.py) or, for Stable-Baselines3, envs/sb3.py.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from omegaconf import DictConfig

import envs
from envs import numpy_io
from envs.numpy_io import check_seed
from envs.config import load_env_cfg


class TurtleBot3NavEnv(gymnasium.Env):
    """A single env on either engine. `terminated` on collision (or a reached goal when goals do not
    respawn), `truncated` at the timeout (env.max_episode_steps), as the VecEnv's `time_outs` says.

    The core resets itself on an ending step, as the VecEnv does: `reset()` right after one starts the episode
    it reset to (the spawn and its goal: a new one, or after a failure under env.goal.on_failure=keep the same),
    so episode after episode matches `envs.make(cfg, 1, backend)`.
    Any other `reset()`, and `reset(seed=)` (which reseeds the core's generator, `env.gen`, first), restarts
    from the spawn and the first goal.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        cfg: DictConfig | dict[str, Any] | None = None,
        env: str = "turtlebot3_stage2",
        reward: str = "progress",
        backend: str = "batched",
        compile: bool = False,
    ):
        self.core = envs.make(cfg if cfg is not None else load_env_cfg(env, reward), 1, backend, compile=compile)
        self.observation_space = numpy_io.observation_space(self.core)
        self.action_space = numpy_io.action_space()
        self._next_obs: np.ndarray | None = None  # after an ending step: the new episode's first observation

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_seed(seed)
        super().reset(seed=seed)
        if seed is not None:
            self.core.gen.manual_seed(seed)
        if seed is None and self._next_obs is not None:
            obs = self._next_obs
        else:
            obs = numpy_io.reset(self.core)[0]
        self._next_obs = None
        return obs, {}

    def step(self, action):
        action = np.asarray(action, np.float32)
        if action.shape != (2,):  # the core would see (1, 3) or (1, 1, 2): say it in this env's own terms
            raise ValueError(f"action of shape {action.shape} is invalid: must be (2,), one (v, w) in [-1, 1]^2.")
        s = numpy_io.step(self.core, action[None])
        ended = bool(len(s.ended))
        # gymnasium wants the last observation of an ending episode (the core has already reset); on a step
        # where the goal respawns, the observation of the new goal, which the next action is chosen from
        obs = s.final_obs[0] if ended else s.obs[0]
        self._next_obs = s.obs[0] if ended else None
        info = {"goal_reached": bool(s.goal_reached[0]), "collision": bool(s.collision[0])}
        return obs, float(s.reward[0]), bool(s.terminated[0]), bool(s.truncated[0]), info

    def close(self) -> None:
        self.core.close()
