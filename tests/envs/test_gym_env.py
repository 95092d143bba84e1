"""The gymnasium wrapper: registered id, spaces, the env checker, an episode that ends, and the VecEnv at N = 1
behind it, step for step (terminated / truncated / terminal observation as its extras say)."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import envs  # (also registers lyapnav/TurtleBot3Stage2-v0)
from envs.gym_env import TurtleBot3NavEnv
from tests.conftest import make_env


def short_cfg():
    """The default env config with 40-step episodes: they end by time too (the adapters' tests)."""
    cfg = envs.load_env_cfg()
    cfg.max_episode_steps = 40
    return cfg


def steering(obs: np.ndarray, rng: np.random.Generator, beams: int) -> np.ndarray:
    """A random speed and a turn toward the goal plus noise: collisions, goals and timeouts all happen."""
    u = rng.uniform(-1, 1, 2)
    return np.array([u[0], np.clip(obs[beams] / math.pi + 0.5 * u[1], -1, 1)], np.float32)


def test_registered_env_passes_gymnasium_checker():
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (26,) and obs.dtype == np.float32
    assert env.action_space.shape == (2,)


def test_episode_terminates_on_collision_with_terminal_obs():
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0", backend="pybullet")
    env.reset(seed=0)
    # drive straight ahead from the origin: the wall at x = 1.85 stops it after ~(1.85 - 0.13) / 0.044 steps
    for t in range(100):
        obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["collision"]
    assert t == 39  # 1.72 m at 0.044 m per step: the 40th step brings the wall under 0.13 m
    assert obs[0] < 0.13 and reward < -100


@pytest.mark.parametrize("backend, stage, overrides", [
    ("batched", "turtlebot3_stage2", {"max_episode_steps": 40, "robot.randomize_spawn": True}),
    # reaching a goal ends the episode, and a failure draws a new goal (ROS 2's rules)
    ("batched", "turtlebot3_stage2", {"max_episode_steps": 40, "goal.on_reach": "end", "goal.on_failure": "new"}),
    ("pybullet", "turtlebot3_stage4", {"max_episode_steps": 80}),  # boxes and two moving cylinders
])
def test_gym_env_is_the_vecenv_at_one_env(backend, stage, overrides):
    # the gym env's step and its reset after each ending step give the VecEnv's episodes, one after another
    vec = make_env(envs.load_env_cfg(stage), 1, backend, seed=3, **overrides)
    gym = TurtleBot3NavEnv(vec.world.cfg, backend=backend)
    obs, _ = gym.reset(seed=3)
    np.testing.assert_array_equal(obs, vec.reset()["policy"][0].numpy())
    rng = np.random.default_rng(0)
    counts = {"terminated": 0, "truncated": 0, "goal_reached": 0}
    for t in range(700):
        a = steering(obs, rng, vec.beams)
        obs, reward, terminated, truncated, info = gym.step(a)
        td, rew, done, extras = vec.step(torch.from_numpy(a)[None])
        time_out = bool(extras["time_outs"][0])
        assert (terminated, truncated) == (bool(done[0]) and not time_out, time_out), f"step {t}"
        assert info == {"goal_reached": bool(extras["goal_reached"][0]), "collision": bool(extras["collision"][0])}
        assert reward == float(rew[0])
        # an ending step shows the episode's last observation; the next reset, the one the VecEnv reset to
        np.testing.assert_array_equal(obs, (extras["terminal_obs"] if done[0] else td["policy"])[0].numpy())
        if terminated or truncated:
            obs, _ = gym.reset()
            np.testing.assert_array_equal(obs, td["policy"][0].numpy())
        counts = {"terminated": counts["terminated"] + terminated, "truncated": counts["truncated"] + truncated,
                  "goal_reached": counts["goal_reached"] + info["goal_reached"]}
    assert min(counts.values()) >= 2, counts  # every kind of ending, and goals, several times
    gym.close(), vec.close()


def test_reset_mid_episode_restarts_and_reset_seed_reseeds_the_core():
    env = TurtleBot3NavEnv(backend="batched")
    first, _ = env.reset(seed=5)
    for _ in range(5):
        env.step(np.array([1.0, 0.3], np.float32))
    again, _ = env.reset()  # mid-episode: the spawn and the first goal again
    np.testing.assert_array_equal(again, first)
    # random spawns draw from the core's generator: one seed, one spawn and one episode; another seed, another
    cfg = envs.load_env_cfg()
    cfg.robot.randomize_spawn = True
    env = TurtleBot3NavEnv(cfg)
    runs = []
    for seed in (11, 11, 12):
        runs.append([env.reset(seed=seed)[0]] + [env.step(np.array([0.5, 0.5], np.float32))[0] for _ in range(50)])
    np.testing.assert_array_equal(np.stack(runs[0]), np.stack(runs[1]))
    assert not np.array_equal(runs[0][0], runs[2][0])


# --- issue 35 (Low): the adapters take one action per env, finite, and a seed torch can hold ---------------------

@pytest.mark.parametrize("action, says", [
    (np.zeros(3), "action of shape (3,) is invalid: must be (2,)"),  # was stepped, its third column dropped
    (np.zeros((1, 2)), "action of shape (1, 2) is invalid: must be (2,)"),  # was an IndexError
    (np.zeros(1), "action of shape (1,) is invalid: must be (2,)"),
    (np.array([np.inf, 0.0]), "actions contain NaN or infinity"),  # was clipped to v_max while NaN was refused
])
def test_the_single_env_refuses_an_action_that_is_not_one_finite_pair(action, says):
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert str(err.value).startswith(says)


@pytest.mark.parametrize("actions", [np.zeros((4, 3)), np.zeros((1, 2)), np.zeros(2)])
def test_the_vector_env_neither_broadcasts_nor_drops_a_column(actions):
    from envs.gym_vector import NavVectorEnv

    venv = NavVectorEnv(envs.make(envs.load_env_cfg(), 4))
    venv.reset(seed=1)
    with pytest.raises(ValueError, match=rf"^actions of shape \({', '.join(map(str, actions.shape))},?\) are invalid: "
                                         r"must be \(4, 2\)"):
        venv.step(actions)
    venv.step(np.zeros((4, 2)))  # the one shape it takes


@pytest.mark.parametrize("seed", [2**64, -1, 1.5])
def test_a_seed_torch_cannot_hold_is_one_sentence(seed):
    env = gymnasium.make("lyapnav/TurtleBot3Stage2-v0")
    with pytest.raises(envs.ConfigError, match=r"^seed = .* is invalid: must be an integer in \[0, 2\^64\) or None"):
        env.reset(seed=seed)
    env.reset(seed=2**64 - 1)  # the largest it takes
