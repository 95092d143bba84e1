"""NavVecEnv as a Stable-Baselines3 VecEnv: all N envs in one batched step, as SB3's algorithms expect them.

    from envs.sb3 import Sb3NavVecEnv
    venv = Sb3NavVecEnv(envs.make(envs.load_env_cfg(), num_envs=16))
    model = stable_baselines3.PPO("MlpPolicy", venv, seed=0).learn(50_000)

Needs stable-baselines3 (the bench extra). SB3's conventions, which DummyVecEnv + Monitor over the gym env
(envs/gym_env.py) give too: numpy arrays, one info dict per env, the returned observation of an ended env is its
new episode's first (NavVecEnv auto-resets), the last one is info["terminal_observation"], a time-out is
info["TimeLimit.truncated"] (so SB3 bootstraps it), and info["episode"] = {"r", "l", "t"} at every episode end,
as Monitor writes it, for SB3's episode logger and evaluate_policy.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from envs import numpy_io
from envs.config import require
from envs.nav_env import NavVecEnv
from envs.numpy_io import check_seed

# gymnasium.Env attributes SB3 asks every env for, which NavVecEnv does not have: nothing renders
ENV_DEFAULTS: dict[str, Any] = {"render_mode": None}


class Sb3NavVecEnv(VecEnv):
    """SB3's VecEnv over one NavVecEnv. Its N envs share that one object: get_attr splits the per-env state
    (NavVecEnv.PER_ENV) into rows and gives anything else once per env; set_attr writes per-env state env by
    env and anything else for all; env_method runs once, for all envs, and gives its result once per env."""

    def __init__(self, env: NavVecEnv):
        self.env = env
        self._actions: np.ndarray | None = None
        self._t_start = time.time()  # Monitor's "t": seconds since the start
        super().__init__(env.num_envs, numpy_io.observation_space(env), numpy_io.action_space())

    # ---- stepping -----------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        # one generator draws for every env (NavVecEnv.gen): the first env's seed, seed() + 0, seeds it
        check_seed(self._seeds[0])
        if self._seeds[0] is not None:
            self.env.gen.manual_seed(self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return numpy_io.reset(self.env)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.float32)

    def step_wait(self) -> VecEnvStepReturn:
        s = numpy_io.step(self.env, self._actions)
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": t} for t in s.truncated.tolist()]
        t = round(time.time() - self._t_start, 6)
        for k, i in enumerate(s.ended.tolist()):
            infos[i]["terminal_observation"] = s.final_obs[k]
            infos[i]["episode"] = {"r": float(s.episode_return[k]), "l": int(s.episode_length[k]), "t": t}
        return s.obs, s.reward, s.terminated | s.truncated, infos

    def close(self) -> None:
        self.env.close()

    # ---- the envs' attributes and methods ----------------------------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        ids = self._ids(indices)
        if attr_name in NavVecEnv.PER_ENV:
            return list(getattr(self.env, attr_name)[ids].cpu().numpy())
        if not hasattr(self.env, attr_name) and attr_name in ENV_DEFAULTS:
            return [ENV_DEFAULTS[attr_name]] * len(ids)
        return [getattr(self.env, attr_name)] * len(ids)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        ids = self._ids(indices)
        if attr_name in NavVecEnv.PER_ENV:
            state = getattr(self.env, attr_name)
            with torch.inference_mode():  # where the adapter keeps the env (envs/numpy_io.py)
                state[ids] = torch.as_tensor(np.asarray(value), dtype=state.dtype, device=state.device)
            return
        require(len(ids) == self.num_envs, "indices", indices,
                f"must be every env: {attr_name} is one value for all {self.num_envs} envs")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        ids = self._ids(indices)
        require(len(ids) == self.num_envs, "indices", indices,
                f"must be every env: NavVecEnv.{method_name} runs once for all {self.num_envs} envs")
        with torch.inference_mode():
            return [getattr(self.env, method_name)(*method_args, **method_kwargs)] * len(ids)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # every env reports its episodes as SB3's Monitor does (info["episode"]), so evaluate_policy reads them
        return [wrapper_class is Monitor] * len(self._ids(indices))

    # ---- helpers ------------------------------------------------------------------------------
    def _ids(self, indices: VecEnvIndices) -> list[int]:
        ids = list(self._get_indices(indices))
        require(all(0 <= i < self.num_envs for i in ids), "indices", indices,
                f"must be env indices in [0, {self.num_envs})")
        return ids
