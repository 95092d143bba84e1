"""The Stable-Baselines3 VecEnv adapter (envs/sb3.py): SB3's checks, its conventions as DummyVecEnv + Monitor
give them over the gym env, the VecEnv's numbers at any N, the attribute seams, and PPO learning on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3", reason="stable-baselines3 (the bench extra) is not installed")

from stable_baselines3 import PPO
from stable_baselines3.common import env_checker
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import check_for_correct_spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan

import envs
from envs.gym_env import TurtleBot3NavEnv
from envs.sb3 import Sb3NavVecEnv
from tests.conftest import NUM_ENVS
from tests.envs.test_gym_env import short_cfg, steering


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
def test_passes_sb3_checks(backend):
    # SB3 has no VecEnv checker: its gym env checker on the single env, its space check, a VecCheckNan'd rollout
    env_checker.check_env(TurtleBot3NavEnv(backend=backend), warn=True)
    venv = VecCheckNan(Sb3NavVecEnv(envs.make(short_cfg(), NUM_ENVS, backend)), raise_exception=True)
    single = TurtleBot3NavEnv(backend=backend)
    check_for_correct_spaces(venv, single.observation_space, single.action_space)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (NUM_ENVS, 26) and obs.dtype == np.float32
    rng, ends = np.random.default_rng(0), 0
    for _ in range(100):
        obs, rew, dones, infos = venv.step(rng.uniform(-1, 1, (NUM_ENVS, 2)).astype(np.float32))
        assert all(single.observation_space.contains(o) for o in obs)
        assert rew.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == NUM_ENVS
        ends += int(dones.sum())
    assert ends >= NUM_ENVS  # at least one episode per env: by 40 steps each
    venv.close()


def test_sb3_conventions_as_dummy_vec_env_with_monitor():
    # SB3's own reference at N = 1: DummyVecEnv of Monitor(gym env): same arrays, same SB3 info keys
    ours = Sb3NavVecEnv(envs.make(short_cfg(), 1))
    theirs = DummyVecEnv([lambda: Monitor(TurtleBot3NavEnv(short_cfg()))])
    ours.seed(4), theirs.seed(4)
    obs = ours.reset()
    np.testing.assert_array_equal(obs, theirs.reset())
    rng, ends = np.random.default_rng(0), 0
    for t in range(400):
        a = steering(obs[0], rng, 24)[None]
        obs, rew, dones, infos = ours.step(a)
        o2, r2, d2, i2 = theirs.step(a)
        np.testing.assert_array_equal(obs, o2, err_msg=f"step {t}")
        np.testing.assert_array_equal(rew, r2)
        np.testing.assert_array_equal(dones, d2)
        (info,), (ref,) = infos, i2
        assert info["TimeLimit.truncated"] == ref["TimeLimit.truncated"]
        assert ("terminal_observation" in info) == ("terminal_observation" in ref) == bool(dones[0])
        if dones[0]:
            np.testing.assert_array_equal(info["terminal_observation"], ref["terminal_observation"])
            # Monitor sums float64 and rounds to 6 places; the VecEnv sums float32
            assert info["episode"]["r"] == pytest.approx(ref["episode"]["r"], abs=1e-3)
            assert info["episode"]["l"] == ref["episode"]["l"]
            ends += 1
    assert ends >= 5


def test_infos_are_the_vecenvs_extras_at_any_n():
    venv = Sb3NavVecEnv(envs.make(short_cfg(), NUM_ENVS, seed=1))
    ref = envs.make(short_cfg(), NUM_ENVS, seed=1)
    np.testing.assert_array_equal(venv.reset(), ref.reset()["policy"].numpy())
    rng, truncations = np.random.default_rng(1), 0
    for _ in range(150):
        a = rng.uniform(-1, 1, (NUM_ENVS, 2)).astype(np.float32)
        obs, rew, dones, infos = venv.step(a)
        td, r, done, extras = ref.step(torch.from_numpy(a))
        np.testing.assert_array_equal(obs, td["policy"].numpy())
        np.testing.assert_array_equal(rew, r.numpy())
        np.testing.assert_array_equal(dones, done.numpy())
        assert [i["TimeLimit.truncated"] for i in infos] == extras["time_outs"].tolist()
        ended = done.nonzero().squeeze(1).tolist()
        assert [i for i, info in enumerate(infos) if "episode" in info] == ended
        for k, i in enumerate(ended):
            np.testing.assert_array_equal(infos[i]["terminal_observation"], extras["terminal_obs"][i].numpy())
            assert infos[i]["episode"]["r"] == float(extras["episode"]["return"][k])
            assert infos[i]["episode"]["l"] == int(extras["episode"]["length"][k])
        truncations += int(extras["time_outs"].sum())
    assert truncations >= 1


def test_attributes_methods_and_wrappers():
    venv = Sb3NavVecEnv(envs.make(envs.load_env_cfg(), NUM_ENVS))
    venv.reset()
    assert venv.get_attr("render_mode") == [None] * NUM_ENVS and venv.render_mode is None
    assert venv.get_attr("max_episode_length", [0, 2]) == [500, 500]
    # per-env state comes back row by row and is written env by env
    np.testing.assert_array_equal(np.stack(venv.get_attr("pose")), venv.env.pose.numpy())
    venv.set_attr("pose", [0.5, -0.5, 1.0], indices=[2])
    assert venv.get_attr("pose", 2)[0].tolist() == [0.5, -0.5, 1.0] and venv.env.pose[1].tolist() == [0, 0, 0]
    venv.set_attr("max_episode_length", 30)
    assert venv.env.max_episode_length == 30
    with pytest.raises(envs.ConfigError, match=r"indices = \[1\] is invalid: must be every env: max_episode_length"):
        venv.set_attr("max_episode_length", 20, indices=[1])
    with pytest.raises(envs.ConfigError, match=r"indices = \[7\] is invalid: must be env indices in \[0, 4\)"):
        venv.get_attr("pose", [7])
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")
    assert not venv.has_attr("no_such_attribute")
    times = venv.env_method("sim_time")
    assert len(times) == NUM_ENVS and times[0].shape == (NUM_ENVS,)
    with pytest.raises(envs.ConfigError, match="must be every env: NavVecEnv.reset runs once"):
        venv.env_method("reset", indices=[0])
    assert venv.env_is_wrapped(Monitor) == [True] * NUM_ENVS and venv.env_is_wrapped(DummyVecEnv, 1) == [False]
    assert venv.seed(5) == [5, 6, 7, 8]
    venv.close()


def test_ppo_learns_on_the_adapter():
    # 16 envs, 40-step episodes, 16,384 env steps (~5 s): the deterministic policy's mean episode return on fixed
    # evaluation episodes rises from ~57 (straight ahead at half speed) to 200-260 over seeds 0-4

    def evaluate(model) -> float:
        venv = Sb3NavVecEnv(envs.make(short_cfg(), 8, seed=123))
        venv.seed(123)
        returns, _ = evaluate_policy(model, venv, n_eval_episodes=32, deterministic=True, return_episode_rewards=True)
        return float(np.mean(returns))

    model = PPO("MlpPolicy", Sb3NavVecEnv(envs.make(short_cfg(), 16)), n_steps=64, batch_size=256, n_epochs=4,
                learning_rate=1e-3, seed=0, device="cpu")
    before = evaluate(model)
    model.learn(16_384)
    after = evaluate(model)
    assert len(model.ep_info_buffer) > 0  # SB3's episode logger read the adapter's info["episode"]
    assert after > before + 100, (before, after)  # seed 0: 57.7 -> 217.0
