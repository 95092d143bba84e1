"""The gymnasium VectorEnv adapter (envs/gym_vector.py): make_vec's vector entry point, spaces, same-step
autoreset as gymnasium's own SyncVectorEnv does it over the gym env, and the VecEnv's numbers at any N."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import envs
from envs.gym_env import TurtleBot3NavEnv
from envs.gym_vector import NavVectorEnv, make_vector_env
from tests.conftest import NUM_ENVS
from tests.envs.test_gym_env import short_cfg, steering


def test_make_vec_gives_the_batched_adapter_with_its_spaces():
    venv = gymnasium.make_vec("lyapnav/TurtleBot3Stage2-v0", num_envs=NUM_ENVS, vectorization_mode="vector_entry_point",
                              env="turtlebot3_stage4", backend="pybullet")
    assert isinstance(venv, NavVectorEnv) and venv.num_envs == NUM_ENVS
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert venv.env.world.cfg["name"] == "turtlebot3_stage4" and type(venv.env).__name__ == "PybulletNavEnv"
    single = TurtleBot3NavEnv(env="turtlebot3_stage4")
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space.shape == (NUM_ENVS, 26) and venv.action_space.shape == (NUM_ENVS, 2)
    obs, infos = venv.reset(seed=0)
    assert obs.dtype == np.float32 and obs in venv.observation_space and infos == {}
    venv.action_space.seed(0)
    for _ in range(20):
        obs, rew, terminated, truncated, _ = venv.step(venv.action_space.sample())
        assert obs in venv.observation_space
        assert rew.shape == terminated.shape == truncated.shape == (NUM_ENVS,)
        assert (rew.dtype, terminated.dtype, truncated.dtype) == (np.float64, np.bool_, np.bool_)
    venv.close()
    assert venv.closed


def test_same_step_autoreset_as_gymnasiums_sync_vector_env():
    # gymnasium's own implementation of the mode, over the gym env: the same arrays and infos, exactly
    ours = make_vector_env(1, short_cfg())
    theirs = SyncVectorEnv([lambda: TurtleBot3NavEnv(short_cfg())], autoreset_mode=AutoresetMode.SAME_STEP)
    obs, info = ours.reset(seed=7)
    assert data_equivalence((obs, info), theirs.reset(seed=7), exact=True)
    rng, ended = np.random.default_rng(0), 0
    for t in range(400):
        a = steering(obs[0], rng, 24)[None]
        out = ours.step(a)
        assert data_equivalence(out, theirs.step(a), exact=True), f"step {t}"
        obs, ended = out[0], ended + bool(out[2][0] or out[3][0])
    assert ended >= 5


def test_steps_are_the_vecenvs_with_final_obs_in_infos():
    vec = envs.make(short_cfg(), NUM_ENVS, seed=2)
    ref = envs.make(short_cfg(), NUM_ENVS, seed=2)
    venv = RecordEpisodeStatistics(NavVectorEnv(vec))
    obs, _ = venv.reset()
    np.testing.assert_array_equal(obs, ref.reset()["policy"].numpy())
    rng, episodes = np.random.default_rng(1), 0
    for _ in range(200):
        a = np.stack([steering(o, rng, 24) for o in obs])
        obs, rew, terminated, truncated, infos = venv.step(a)
        td, r, done, extras = ref.step(torch.from_numpy(a))
        np.testing.assert_array_equal(obs, td["policy"].numpy())
        np.testing.assert_array_equal(rew, r.numpy().astype(np.float64))
        np.testing.assert_array_equal(truncated, extras["time_outs"].numpy())
        np.testing.assert_array_equal(terminated, (done & ~extras["time_outs"]).numpy())
        ended = done.numpy()
        if not ended.any():
            assert "final_obs" not in infos
            continue
        np.testing.assert_array_equal(infos["_final_obs"], ended)
        for i in np.flatnonzero(ended):
            np.testing.assert_array_equal(infos["final_obs"][i], extras["terminal_obs"][i].numpy())
        assert all(x is None for x in infos["final_obs"][~ended])
        np.testing.assert_array_equal(infos["final_info"]["collision"], (extras["collision"] & done).numpy())
        # gymnasium's episode statistics (same-step mode) are the VecEnv's own episode totals
        np.testing.assert_array_equal(infos["_episode"], ended)
        np.testing.assert_allclose(infos["episode"]["r"][ended], extras["episode"]["return"].numpy(), rtol=1e-5)
        np.testing.assert_array_equal(infos["episode"]["l"][ended], extras["episode"]["length"].numpy())
        episodes += int(ended.sum())
    assert episodes >= 10


def test_reset_seed_is_one_int_for_all_envs():
    venv = make_vector_env(NUM_ENVS)
    a, _ = venv.reset(seed=3)
    venv.step(np.zeros((NUM_ENVS, 2), np.float32))
    b, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(envs.ConfigError, match=r"seed = \[1, 2, 3, 4\] is invalid: must be an integer in \[0, 2\^64\) or None"):
        venv.reset(seed=[1, 2, 3, 4])
