"""lyapnav's task: TurtleBot3 navigation in any world of conf/env/ (ROBOTIS stages 1-4, random layouts), N envs
on two engines behind rsl_rl's VecEnv.

    env = envs.make(envs.load_env_cfg("turtlebot3_stage2"), num_envs=64, backend="batched", seed=0)
    obs = env.get_observations()["policy"]          # [64, 26]
    obs, rew, done, extras = env.step(actions)      # actions in [-1, 1]^2

The same env for other libraries: gymnasium.make / make_vec("lyapnav/TurtleBot3Stage2-v0") (envs/gym_env.py,
envs/gym_vector.py; `env=` picks the world) and Stable-Baselines3's VecEnv (envs/sb3.py).
"""

from __future__ import annotations

from typing import Any

import gymnasium
from omegaconf import DictConfig

from envs.batched import BatchedNavEnv
from envs.config import ConfigError, choose, load_env_cfg, require
from envs.nav_env import NaNActionError, NavVecEnv
from envs.observation import observation_size
from envs.pybullet_engine import PybulletNavEnv
from envs.world import World

BACKENDS: dict[str, type[NavVecEnv]] = {"batched": BatchedNavEnv, "pybullet": PybulletNavEnv}


def make(
    cfg: DictConfig | dict[str, Any], num_envs: int, backend: str = "batched", seed: int = 0, device: str = "cpu",
    compile: bool = False,
) -> NavVecEnv:
    """Build `num_envs` envs of the composed env config `cfg` on `backend` ("batched" or "pybullet").

    compile: run the step's pure part as one AOTInductor call (envs/step_kernel.py; batched only): several times
    faster at few envs, equal to eager to float32 rounding rather than bit for bit. Training never uses it."""
    require(isinstance(compile, bool), "compile", compile, "must be true or false")
    engine = choose(BACKENDS, "backend", backend)
    env = engine(World.from_cfg(cfg), num_envs, seed=seed, device=device)
    if compile:
        from envs.step_kernel import compile_step  # torch.export and inductor load only when asked for

        try:
            compile_step(env)
        except BaseException:
            env.close()  # a refused or failed build leaves no engine behind (pybullet's client)
            raise
    return env


gymnasium.register(
    id="lyapnav/TurtleBot3Stage2-v0",
    entry_point="envs.gym_env:TurtleBot3NavEnv",
    vector_entry_point="envs.gym_vector:make_vector_env",
)

__all__ = ["BACKENDS", "ConfigError", "NaNActionError", "NavVecEnv", "World", "load_env_cfg", "make", "observation_size"]
