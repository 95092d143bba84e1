"""Shaping formulas against hand-computed numbers, the rollout boundary, and config validation."""

from __future__ import annotations

import pathlib

import pytest
import torch
from omegaconf import OmegaConf

from envs.config import to_dict
from pipeline.shaping import SHAPINGS, Shaping, Steps, lyapunov, lyapunov_value, potential

GAMMA = 0.5
ETA = 0.4
SHAPING_DIR = pathlib.Path(__file__).parents[2] / "conf" / "shaping"


def test_lyapunov_hand_computed() -> None:
    # T = 3 steps, N = 2 envs; env 1 ends its episode at t = 0
    rewards = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    dones = torch.tensor([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    shaped = lyapunov(rewards, dones, GAMMA, ETA)
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t)
    # t=0: env 0: 1 + 0.4 * (0.5 * 3 - 1) = 1.2;  env 1 (done): 2 + 0.4 * (0 - 2) = 1.2
    # t=1: env 0: 3 + 0.4 * (0.5 * 5 - 3) = 2.8;  env 1: 4 + 0.4 * (0.5 * 6 - 4) = 3.6
    # t=2 has no r_3: not returned
    expected = torch.tensor([[1.2, 1.2], [2.8, 3.6]])
    torch.testing.assert_close(shaped, expected)


def test_lyapunov_rollout_boundary_is_exact_when_the_last_step_is_held_back() -> None:
    # Two rollouts of 2 trained steps each; each sees the next rollout's first step as look-ahead
    rewards = torch.tensor([[1.0], [-2.0], [4.0], [0.5], [3.0]])
    dones = torch.tensor([[0.0], [1.0], [0.0], [0.0], [0.0]])
    whole = lyapunov(rewards, dones, GAMMA, ETA)
    first = lyapunov(rewards[0:3], dones[0:3], GAMMA, ETA)
    second = lyapunov(rewards[2:5], dones[2:5], GAMMA, ETA)
    torch.testing.assert_close(torch.cat((first, second)), whole)
    # At the boundary (t = 1, done): -2 + 0.4 * (0 - (-2)) = -1.2; t = 3: 0.5 + 0.4 * (1.5 - 0.5) = 0.9
    torch.testing.assert_close(whole[1], torch.tensor([-1.2]))
    torch.testing.assert_close(whole[3], torch.tensor([0.9]))


def test_lyapunov_eta_zero_is_identity_and_eta_one_is_next_reward() -> None:
    rewards = torch.tensor([[1.0], [3.0], [5.0]])
    dones = torch.zeros(3, 1)
    torch.testing.assert_close(lyapunov(rewards, dones, GAMMA, 0.0), rewards[:-1])
    # eta = 1: r~_t = gamma * r_{t+1}
    torch.testing.assert_close(lyapunov(rewards, dones, GAMMA, 1.0), torch.tensor([[1.5], [2.5]]))


def test_lyapunov_value_hand_computed() -> None:
    values = torch.tensor([[2.0], [4.0], [8.0]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])
    # L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t)
    # t=0: 2 + 0.4 * (0.5 * 4 - 2) = 2.0;  t=1 (done): 4 + 0.4 * (0 - 4) = 2.4
    torch.testing.assert_close(lyapunov_value(values, dones, GAMMA, ETA), torch.tensor([[2.0], [2.4]]))


def test_potential_hand_computed_with_goal_collision_and_time_out() -> None:
    # One step for 4 envs: plain, goal reached (absorbing), collision (absorbing), time-out (s' before reset)
    obs = torch.zeros(1, 4, 26)
    next_obs = torch.zeros(1, 4, 26)
    obs[0, :, 25] = torch.tensor([1.0, 0.3, 0.8, 2.0])
    next_obs[0, :, 25] = torch.tensor([0.9, 2.5, 0.7, 1.8])
    absorbing = torch.tensor([[0.0, 1.0, 1.0, 0.0]])
    shaped = potential(obs, next_obs, absorbing, GAMMA, scale=2.0, distance_index=25)
    # F = gamma * (1 - b) * Phi(s') - Phi(s), Phi = -2 * d
    # plain: 0.5 * (-1.8) + 2.0 = 1.1;  goal: 0 + 0.6 = 0.6 (not 0.5 * (-5) + 0.6: the new goal's distance)
    # collision: 0 + 1.6 = 1.6;  time-out: 0.5 * (-3.6) + 4.0 = 2.2
    torch.testing.assert_close(shaped, torch.tensor([[1.1, 0.6, 1.6, 2.2]]))


def test_shaping_lookup_takes_t_plus_one_steps_and_returns_t() -> None:
    steps = Steps(
        rewards=torch.tensor([[1.0], [3.0], [5.0]]),
        dones=torch.zeros(3, 1),
        absorbing=torch.zeros(3, 1),
        obs=torch.zeros(3, 1, 26),
        next_obs=torch.zeros(3, 1, 26),
    )
    values = torch.tensor([[2.0], [4.0], [8.0]])
    for name, (_, _, keys) in SHAPINGS.items():
        params = {"eta": ETA, "scale": 1.0, "distance_index": 25}
        shaping = Shaping({"name": name, **{k: params[k] for k in keys}}, GAMMA)
        assert shaping.rewards(steps).shape == (2, 1)
        assert shaping.values(values, steps.dones).shape == (2, 1)
    lyap = Shaping({"name": "lyapunov", "eta": ETA}, GAMMA)
    # 1 + 0.4 * (1.5 - 1) = 1.2; 3 + 0.4 * (2.5 - 3) = 2.8
    torch.testing.assert_close(lyap.rewards(steps), torch.tensor([[1.2], [2.8]]))
    torch.testing.assert_close(lyap.values(values, steps.dones), values[:-1])
    assert not lyap.shapes_values and Shaping({"name": "lyapunov_value", "eta": ETA}, GAMMA).shapes_values
    torch.testing.assert_close(Shaping(None, GAMMA).rewards(steps), steps.rewards[:-1])


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"name": "lyapnov", "eta": 0.4}, r"shaping.name is 'lyapnov'; allowed: none, lyapunov"),
        ({"name": "lyapunov", "eta": 1.5}, r"shaping.eta is 1.5; allowed: a number in \[0, 1\]"),
        ({"name": "lyapunov", "eta": -0.1}, r"shaping.eta is -0.1"),
        ({"name": "lyapunov"}, r"missing \['eta'\]"),
        ({"name": "none", "eta": 0.4}, r"unknown \['eta'\]"),
    ],
)
def test_bad_shaping_config_is_one_clear_sentence(cfg: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Shaping(cfg, GAMMA)


def test_every_shaping_config_file_builds() -> None:
    names = set()
    for path in sorted(SHAPING_DIR.glob("*.yaml")):
        shaping = Shaping(to_dict(OmegaConf.load(path)), GAMMA)
        assert shaping.name == path.stem
        names.add(shaping.name)
    assert names == set(SHAPINGS)


def test_holdback_releases_each_step_shaped_once_its_successor_is_known() -> None:
    from pipeline.runners.holdback import HoldBack, env_step

    hold = HoldBack(Shaping({"name": "lyapunov", "eta": 0.5}, 0.5))
    obs = torch.zeros(2, 26)
    steps = [
        # rewards, dones, time-outs: env 1 times out at step 0
        (torch.tensor([1.0, 4.0]), torch.tensor([False, True]), torch.tensor([False, True])),
        (torch.tensor([2.0, 6.0]), torch.tensor([False, False]), torch.tensor([False, False])),
    ]
    out = []
    for r, d, t in steps:
        extras = {"time_outs": t, "terminal_obs": torch.ones(2, 26)}
        out.append(hold.push(env_step(obs, torch.zeros(2, 2), obs + 2, r, d, extras), carry=len(out)))
    assert out[0] is None
    shaped, carry = out[1]
    # r~_0 = r_0 + eta * (gamma * r_1 * (1 - d_0) - r_0): env 0 1 + 0.5 * (1 - 1) = 1; env 1 (done) 4 - 2 = 2
    assert carry == 0 and shaped["rewards"].tolist() == [1.0, 2.0] and shaped["raw_rewards"].tolist() == [1.0, 4.0]
    # a time-out is done, not terminated; its s' is the pre-reset observation, elsewhere the returned one
    assert shaped["terminated"].tolist() == [0.0, 0.0] and shaped["dones"].tolist() == [0.0, 1.0]
    assert shaped["next_obs"][:, 0].tolist() == [2.0, 1.0] and shaped["next_dones"].tolist() == [0.0, 0.0]
    step, carry = hold.drop()
    assert carry == 1 and step["rewards"].tolist() == [2.0, 6.0] and hold.pending is None
