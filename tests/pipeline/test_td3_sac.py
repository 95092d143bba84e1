"""TD3 and SAC: target math by hand, delayed updates, shaped critic losses, real-env training, export."""

from __future__ import annotations

import copy
import math
import pathlib

import numpy as np
import onnxruntime as ort
import pytest
import torch
from dummy_env import DummyVecEnv
from omegaconf import OmegaConf

import envs
from pipeline.runners.train_cfg import bind, build_train_cfg
from pipeline.algorithms.sac import (
    SAC,
    NoNoise,
    SquashedGaussianActor,
    squashed_log_prob,
    temperature_loss,
)
from pipeline.algorithms.td3 import TD3, TwinCritic, smoothed_target_actions
from pipeline.policy_io import export_onnx
from pipeline.recorder import EpisodeLog, EpisodeRecorder
from pipeline.runners.holdback import HoldBack, env_step
from pipeline.runners.off_policy_runner import OffPolicyRunner
from pipeline.shaping import Shaping
from pipeline.tracking import flatten
from tests.conftest import make_env

NUM_ENVS = 4
GAMMA = 0.5
ETA = 0.4
CONF = pathlib.Path(__file__).parents[2] / "conf"
SHAPINGS = {
    "lyapunov": {"name": "lyapunov", "eta": ETA},
    "lyapunov_value": {"name": "lyapunov_value", "eta": ETA},
}


def train_cfg(algo: str) -> dict:
    """The train cfg of conf/algo/<algo>.yaml."""
    return build_train_cfg(OmegaConf.load(CONF / "algo" / f"{algo}.yaml"), algo)


def small_runner(algo: str, shaping: dict | None = None, seed: int = 0, **algorithm) -> OffPolicyRunner:
    """A runner on the dummy env with tiny networks and buffer, for update-level checks."""
    torch.manual_seed(seed)
    cfg = train_cfg(algo)
    cfg["num_warmup_steps"] = 8
    cfg["actor"]["hidden_dims"] = [16, 16]
    cfg["critic"]["hidden_dims"] = [16, 16]
    cfg["algorithm"].update({"buffer_size": 64, "batch_size": 4, "gamma": GAMMA, **algorithm})
    return OffPolicyRunner(DummyVecEnv(num_envs=NUM_ENVS), bind(cfg, shaping))


def real_runner(algo: str, shaping: dict, seed: int = 0, log: EpisodeLog | None = None) -> OffPolicyRunner:
    """A runner on the real batched env (short episodes) with the paper's networks and a short warm-up, advancing
    100 env steps at a time, its episodes recorded into `log` as the train stage records them."""
    torch.manual_seed(seed)
    cfg = train_cfg(algo)
    cfg["num_warmup_steps"] = 64
    cfg["algorithm"]["buffer_size"] = 2048
    env = make_env(envs.load_env_cfg(), NUM_ENVS, seed=seed, max_episode_steps=50)
    return OffPolicyRunner(EpisodeRecorder(env, log or EpisodeLog()), bind(cfg, shaping), chunk_steps=100 // NUM_ENVS)


def constant_critics(alg: TD3 | SAC, online: tuple[float, float], target: tuple[float, float]) -> None:
    """Make Q_i(s, a) = online[i] and Q'_i(s, a) = target[i] for every input (weights zero, output bias)."""
    with torch.no_grad():
        for twin, values in ((alg.critic, online), (alg.target_critic, target)):
            for critic, value in ((twin.q1, values[0]), (twin.q2, values[1])):
                for p in critic.parameters():
                    p.zero_()
                critic.mlp[-1].bias.fill_(value)


def fixed_batch(lookahead: bool) -> dict[str, torch.Tensor]:
    """Four transitions: plain, collision (terminated), time-out (done, not terminated), and plain with the
    next step ending its episode (d_t = 0, d_{t+1} = 1: s'_{t+1} belongs to the next episode)."""
    batch = {
        "obs": torch.zeros(4, 26),
        "actions": torch.zeros(4, 2),
        "rewards": torch.tensor([1.0, 2.0, 0.0, 1.0]),
        "next_obs": torch.zeros(4, 26),
        "terminated": torch.tensor([0.0, 1.0, 0.0, 0.0]),
        "dones": torch.tensor([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]]),
    }
    if lookahead:
        batch["next_next_obs"] = torch.zeros(4, 26)
    return batch


def fill_buffer(alg: TD3 | SAC, steps: int = 3) -> None:
    """Step a dummy env with random actions until the buffer holds (steps - 1) * NUM_ENVS transitions."""
    env, holdback = DummyVecEnv(num_envs=NUM_ENVS), HoldBack(Shaping(None, GAMMA))
    obs = env.get_observations()
    for _ in range(steps):  # as the runner stores them, without its updates
        actions, state = alg.act_random(obs), obs["policy"]
        obs, rewards, dones, extras = env.step(actions)
        shaped = holdback.push(env_step(state, actions, obs["policy"], rewards, dones, extras))
        if shaped is not None:
            alg.store(shaped[0])
    assert alg.can_update and alg.buffer.size == (steps - 1) * NUM_ENVS


def parameters(*modules: torch.nn.Module) -> list[torch.Tensor]:
    """Detached copies of every parameter."""
    return [p.detach().clone() for m in modules for p in m.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    """Whether two parameter lists are equal, element for element."""
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


# ---------------------------------------------------------------------------------------------------
# Target math, by hand


def test_smoothed_target_actions_hand_computed() -> None:
    mu = torch.tensor([[0.2, 0.9], [-0.5, 0.0], [0.1, -0.95]])
    eps = torch.tensor([[0.1, 0.3], [-0.8, 0.6], [0.0, -0.2]])
    actions = smoothed_target_actions(mu, eps, 0.5, torch.ones(2), -torch.ones(2), torch.ones(2))
    # row 0: [0.2 + 0.1, 0.9 + 0.3 = 1.2 -> clipped to the bound 1]
    # row 1: noise clipped to [-0.5, 0.5]: [-0.5 - 0.5, 0 + 0.5]
    # row 2: [0.1 + 0, -0.95 - 0.2 = -1.15 -> -1]
    expected = torch.tensor([[0.3, 1.0], [-1.0, 0.5], [0.1, -1.0]])
    torch.testing.assert_close(actions, expected)
    # action_scale 2, bounds [-2, 2]: noise clipped to [0.5, -0.1], times 2: [1.5 + 1 = 2.5 -> 2, -0.4 - 0.2]
    scaled = smoothed_target_actions(
        torch.tensor([[1.5, -0.4]]), torch.tensor([[0.7, -0.1]]), 0.5, 2.0, -2.0, 2.0
    )
    torch.testing.assert_close(scaled, torch.tensor([[2.0, -0.6]]))


def test_temperature_loss_and_gradient_sign() -> None:
    # Entropy below target: H = -mean log pi = -2 < target -1
    log_alpha = torch.tensor(0.5, requires_grad=True)
    loss = temperature_loss(log_alpha, torch.tensor([1.0, 3.0]), -1.0)
    # (log pi + target) = [0, 2], mean 1: loss = -0.5 * 1, d loss / d log_alpha = -1
    torch.testing.assert_close(loss, torch.tensor(-0.5))
    loss.backward()
    torch.testing.assert_close(log_alpha.grad, torch.tensor(-1.0))
    optimizer = torch.optim.SGD([log_alpha], lr=0.1)
    optimizer.step()
    assert log_alpha.item() == pytest.approx(0.6)  # alpha rises
    # Entropy above target: H = 2 > -1: (log pi + target) = [-4, -2], mean -3, gradient +3: alpha falls
    log_alpha = torch.tensor(0.5, requires_grad=True)
    temperature_loss(log_alpha, torch.tensor([-3.0, -1.0]), -1.0).backward()
    torch.testing.assert_close(log_alpha.grad, torch.tensor(3.0))
    # log pi is a constant to the temperature loss (no gradient into the policy)
    log_prob = torch.tensor([1.0, 3.0], requires_grad=True)
    temperature_loss(torch.tensor(0.5, requires_grad=True), log_prob, -1.0).backward()
    assert log_prob.grad is None


def test_squashed_log_prob_against_direct_computation() -> None:
    u, mean, std, scale = 0.5, 0.2, 0.5, 2.0
    # log N(0.5; 0.2, 0.5^2) = -((0.5 - 0.2) / 0.5)^2 / 2 - log 0.5 - log(2 pi) / 2
    gaussian = -0.5 * 0.6**2 - math.log(0.5) - 0.5 * math.log(2 * math.pi)
    # a = 2 tanh(u): log |da/du| by a central difference (not the closed form the function uses)
    h = 1e-4
    jacobian = (scale * math.tanh(u + h) - scale * math.tanh(u - h)) / (2 * h)
    expected = gaussian - math.log(jacobian)
    got = squashed_log_prob(
        torch.tensor([[u]], dtype=torch.float64),
        torch.tensor([[mean]], dtype=torch.float64),
        torch.tensor([[math.log(std)]], dtype=torch.float64),
        scale,
    )
    assert got.shape == (1,)
    assert got.item() == pytest.approx(expected, abs=1e-5)
    # Independent dimensions: the log-prob of a 2-d sample is the sum over its dimensions
    u2, mean2, log_std2 = torch.tensor([[0.5, -1.0]]), torch.tensor([[0.2, 0.3]]), torch.tensor([[-0.7, 0.1]])
    per_dim = [
        squashed_log_prob(u2[:, j : j + 1], mean2[:, j : j + 1], log_std2[:, j : j + 1], 1.0) for j in (0, 1)
    ]
    torch.testing.assert_close(squashed_log_prob(u2, mean2, log_std2, 1.0), per_dim[0] + per_dim[1])


# ---------------------------------------------------------------------------------------------------
# Updates


def test_td3_critic_loss_hand_computed() -> None:
    alg = small_runner("td3").alg
    constant_critics(alg, online=(1.0, 2.0), target=(4.0, 3.0))
    alg.buffer.sample = lambda: fixed_batch(lookahead=False)
    # V' = min(4, 3) = 3; y = r + gamma * (1 - terminated) * 3 = [2.5, 2, 1.5, 2.5]
    # Q1 = 1: (1.5^2 + 1^2 + 0.5^2 + 1.5^2) / 4 = 5.75 / 4; Q2 = 2: (0.5^2 + 0 + 0.5^2 + 0.5^2) / 4 = 0.75 / 4
    torch.testing.assert_close(alg.update()["critic"], torch.tensor(6.5 / 4))


def test_td3_critic_loss_with_lyapunov_value_hand_computed() -> None:
    alg = small_runner("td3", SHAPINGS["lyapunov_value"]).alg
    assert "next_next_obs" in alg.buffer.data
    constant_critics(alg, online=(1.0, 2.0), target=(4.0, 3.0))
    alg.buffer.sample = lambda: fixed_batch(lookahead=True)
    # V_{t+1} = V_{t+2} = min(4, 3) = 3; L^i_t = Q_i + eta * (gamma * (1 - d_t) * 3 - Q_i)
    # plain:     L^i_t = 0.6 Q_i + 0.6 = [1.2, 1.8]; L_{t+1} = 3 + 0.4 * (1.5 - 3) = 2.4; y = 1 + 1.2 = 2.2
    #            -> (1.2 - 2.2)^2 = 1, (1.8 - 2.2)^2 = 0.16
    # collision: L^i_t = 0.6 Q_i = [0.6, 1.2]; y = 2 -> 1.96, 0.64
    # time-out:  L^i_t = [0.6, 1.2]; L_{t+1} = 3 - 0.4 * 3 = 1.8; y = 0.9 -> 0.09, 0.09
    # next done: L^i_t = [1.2, 1.8] (d_t = 0); L_{t+1} = 3 - 0.4 * 3 = 1.8 (d_{t+1} = 1); y = 1 + 0.9 = 1.9
    #            -> 0.49, 0.01
    # critic loss = (1 + 1.96 + 0.09 + 0.49) / 4 + (0.16 + 0.64 + 0.09 + 0.01) / 4
    torch.testing.assert_close(alg.update()["critic"], torch.tensor(4.44 / 4))


def test_sac_losses_with_lyapunov_value_hand_computed() -> None:
    alg = small_runner("sac", SHAPINGS["lyapunov_value"]).alg
    assert "next_next_obs" in alg.buffer.data and alg.alpha.item() == pytest.approx(0.2)
    constant_critics(alg, online=(1.0, 2.0), target=(4.0, 3.0))
    alg.buffer.sample = lambda: fixed_batch(lookahead=True)
    first = next(alg.actor.parameters())

    def fixed_sample(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # a = 0 and log pi = -1 for every state (kept on the actor's graph so the actor step runs)
        zero = 0.0 * first.sum()
        return torch.zeros(obs.shape[0], 2) + zero, torch.full((obs.shape[0],), -1.0) + zero

    alg.actor.sample = fixed_sample
    losses = alg.update()
    # Soft values V_{t+1} = V_{t+2} = min(4, 3) - 0.2 * (-1) = 3.2
    # plain:     L^i_t = Q_i + 0.4 * (0.5 * 3.2 - Q_i) = [1.24, 1.84]
    #            L_{t+1} = 3.2 + 0.4 * (1.6 - 3.2) = 2.56
    #            y = 1 + 0.5 * 2.56 = 2.28 -> 1.0816, 0.1936
    # collision: L^i_t = [0.6, 1.2]; y = 2 -> 1.96, 0.64
    # time-out:  L^i_t = [0.6, 1.2]; L_{t+1} = 3.2 - 0.4 * 3.2 = 1.92; y = 0.96 -> 0.1296, 0.0576
    # next done: L^i_t = [1.24, 1.84]; L_{t+1} = 1.92 (d_{t+1} = 1); y = 1 + 0.96 = 1.96 -> 0.5184, 0.0144
    # critic loss = (1.0816 + 1.96 + 0.1296 + 0.5184) / 4 + (0.1936 + 0.64 + 0.0576 + 0.0144) / 4
    torch.testing.assert_close(losses["critic"], torch.tensor((3.6896 + 0.9056) / 4))
    # actor, after the critic step: Adam's first step moves each critic's output bias (its only parameter
    # with a gradient: the hidden units are tanh(0) = 0) by lr = 3e-4 toward y, so min(Q1, Q2) = 1.0003;
    # mean(alpha * log pi - min(Q1, Q2)) = 0.2 * -1 - 1.0003 = -1.2003
    torch.testing.assert_close(losses["actor"], torch.tensor(-1.2003))
    # temperature: -log(0.2) * (-1 + target -2) = 3 log 0.2
    torch.testing.assert_close(losses["temperature"], torch.tensor(3.0 * math.log(0.2)))
    torch.testing.assert_close(losses["alpha"], torch.tensor(0.2))
    # Entropy 1 is above the target -2: the temperature went down
    assert alg.alpha.item() < 0.2


def lookahead_batch() -> dict[str, torch.Tensor]:
    """One plain transition whose s'_t and s'_{t+1} differ: first features 2 and 10 (s_t: 0)."""
    next_obs, next_next_obs = torch.zeros(1, 26), torch.zeros(1, 26)
    next_obs[:, 0], next_next_obs[:, 0] = 2.0, 10.0
    return {
        "obs": torch.zeros(1, 26),
        "actions": torch.zeros(1, 2),
        "rewards": torch.tensor([1.0]),
        "next_obs": next_obs,
        "terminated": torch.tensor([0.0]),
        "dones": torch.tensor([[0.0, 0.0]]),
        "next_next_obs": next_next_obs,
    }


def target_twin(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Stub target critics (Q1', Q2')(s, a) = (s_0 + 1, s_0): the clipped value is s_0."""
    return torch.stack((obs[:, 0] + 1.0, obs[:, 0]))


def test_td3_values_of_next_and_next_next_states_hand_computed() -> None:
    # gamma 0.9 (at gamma 0.5 and eta 0.4 the loss happens to be symmetric in V_{t+1} and V_{t+2})
    alg = small_runner("td3", SHAPINGS["lyapunov_value"], gamma=0.9).alg
    constant_critics(alg, online=(1.0, 2.0), target=(0.0, 0.0))
    alg.target_critic = target_twin
    alg.buffer.sample = lookahead_batch
    # V_{t+1} = min(Q1', Q2')(s'_t) = 2, V_{t+2} = min(Q1', Q2')(s'_{t+1}) = 10
    # L_{t+1} = 2 + 0.4 * (0.9 * 10 - 2) = 4.8; y = 1 + 0.9 * 4.8 = 5.32
    # L^i_t = Q_i + 0.4 * (0.9 * 2 - Q_i) = [1.32, 1.92] -> (1.32 - 5.32)^2 + (1.92 - 5.32)^2 = 16 + 11.56
    torch.testing.assert_close(alg.update()["critic"], torch.tensor(27.56))


def test_td3_target_actions_are_the_smoothed_target_policy_hand_computed() -> None:
    def action_twin(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        # Stub target critics (Q1', Q2')(s, a) = (a_0, a_0 + 1): the clipped value is a~'_0
        return torch.stack((actions[:, 0], actions[:, 0] + 1.0))

    batch = {k: v[:1] for k, v in fixed_batch(lookahead=False).items()}  # r = 1, not terminated
    # No smoothing noise: a~' = mu'(s') = tanh(10) ~ 1 (the target actor's output bias 10; the actor's is 0)
    alg = small_runner("td3", target_noise=0.0).alg
    constant_critics(alg, online=(1.0, 2.0), target=(0.0, 0.0))
    with torch.no_grad():
        for p in [*alg.actor.parameters(), *alg.target_actor.parameters()]:
            p.zero_()
        alg.target_actor.mlp[-1].bias.fill_(10.0)
    alg.target_critic, alg.buffer.sample = action_twin, lambda: batch
    # y = 1 + 0.5 * 1 = 1.5 -> (1 - 1.5)^2 + (2 - 1.5)^2 = 0.5
    torch.testing.assert_close(alg.update()["critic"], torch.tensor(0.5))
    # Huge smoothing noise (sigma 100) clipped to c = 0.5 around mu'(s') = 0: a~'_0 = +-0.5, y = 1 +- 0.25
    # -> (1 - 1.25)^2 + (2 - 1.25)^2 = 0.625 or (1 - 0.75)^2 + (2 - 0.75)^2 = 1.625
    # (lr 0 and a zero actor: the critics and mu' = 0 stay put over the 20 updates)
    alg = small_runner("td3", target_noise=100.0, noise_clip=0.5, learning_rate=0.0).alg
    constant_critics(alg, online=(1.0, 2.0), target=(0.0, 0.0))
    with torch.no_grad():
        for p in [*alg.actor.parameters(), *alg.target_actor.parameters()]:
            p.zero_()
    alg.target_critic, alg.buffer.sample = action_twin, lambda: batch
    losses = {round(alg.update()["critic"].item(), 4) for _ in range(20)}
    assert losses == {0.625, 1.625}


def test_sac_values_of_next_and_next_next_states_hand_computed() -> None:
    alg = small_runner("sac", SHAPINGS["lyapunov_value"], gamma=0.9).alg
    constant_critics(alg, online=(1.0, 2.0), target=(0.0, 0.0))
    alg.target_critic = target_twin
    alg.buffer.sample = lookahead_batch
    first = next(alg.actor.parameters())

    def fixed_sample(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # a = 0, log pi(a|s) = -(1 + s_0): -1 at s_t, -3 at s'_t, -11 at s'_{t+1}
        zero = 0.0 * first.sum()
        return torch.zeros(obs.shape[0], 2) + zero, -(1.0 + obs[:, 0]) + zero

    alg.actor.sample = fixed_sample
    losses = alg.update()
    # Soft values: V_{t+1} = 2 - 0.2 * (-3) = 2.6, V_{t+2} = 10 - 0.2 * (-11) = 12.2
    # L_{t+1} = 2.6 + 0.4 * (0.9 * 12.2 - 2.6) = 5.952; y = 1 + 0.9 * 5.952 = 6.3568
    # L^i_t = Q_i + 0.4 * (0.9 * 2.6 - Q_i) = [1.536, 2.136]
    # -> (1.536 - 6.3568)^2 + (2.136 - 6.3568)^2 = 4.8208^2 + 4.2208^2 = 23.24011264 + 17.81515264
    torch.testing.assert_close(losses["critic"], torch.tensor(41.05526528))
    # The actor and the temperature read log pi at s_t (-1): 0.2 * -1 - 1.0003 and -log(0.2) * (-1 - 2)
    torch.testing.assert_close(losses["actor"], torch.tensor(-1.2003))
    torch.testing.assert_close(losses["temperature"], torch.tensor(3.0 * math.log(0.2)))


def test_td3_actor_and_targets_change_only_every_policy_delay_updates() -> None:
    alg = small_runner("td3", policy_delay=2).alg
    fill_buffer(alg)
    pattern = []
    last_actor_loss = None
    for _ in range(5):
        actor, targets = parameters(alg.actor), parameters(alg.target_actor, alg.target_critic)
        critic = parameters(alg.critic)
        losses = alg.update()
        assert not same(critic, parameters(alg.critic))  # the critics step on every call
        actor_moved = not same(actor, parameters(alg.actor))
        assert actor_moved == (not same(targets, parameters(alg.target_actor, alg.target_critic)))
        pattern.append(actor_moved)
        if not actor_moved:
            assert torch.equal(losses["actor"], last_actor_loss)  # the last actor step's loss, reported again
        last_actor_loss = losses["actor"]
        assert set(losses) == {"critic", "actor"}
    assert pattern == [True, False, True, False, True]
    assert alg.num_critic_updates == 5
    # policy_delay 3: the actor and the targets move on calls 1, 4, 7
    alg = small_runner("td3", policy_delay=3).alg
    fill_buffer(alg)
    moved = []
    for _ in range(7):
        actor = parameters(alg.actor)
        alg.update()
        moved.append(not same(actor, parameters(alg.actor)))
    assert moved == [True, False, False, True, False, False, True]


def test_sac_acts_by_sampling_and_infers_the_deterministic_mean() -> None:
    alg = small_runner("sac").alg
    obs = DummyVecEnv(num_envs=NUM_ENVS).get_observations()
    assert isinstance(alg.noise, NoNoise) and alg.target_actor is None
    a, b = alg.act(obs), alg.act(obs)
    assert not torch.equal(a, b) and bool((a.abs() <= 1.0).all())
    x = obs["policy"]
    # act_inference = tanh(mean(s)) * scale + bias, mean = the first half of the MLP's output
    expected = torch.tanh(alg.actor.mlp(x)[:, :2]) * alg.actor.action_scale + alg.actor.action_bias
    torch.testing.assert_close(alg.act_inference(obs), expected)
    torch.testing.assert_close(alg.act_inference(obs), alg.act_inference(obs))
    # The exported policy is the actor itself: it follows every update (never a stale copy)
    policy = alg.get_policy()
    assert policy is alg.actor and policy.mlp[0].in_features == 26
    with torch.no_grad():
        alg.actor.mlp[-1].bias.add_(0.5)
    torch.testing.assert_close(policy(x), alg.act_inference(obs))
    assert not torch.allclose(policy(x), expected)


# ---------------------------------------------------------------------------------------------------
# Configs, networks, bad input


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_paper_networks_and_hyper_parameters(algo: str) -> None:
    raw = OmegaConf.to_container(OmegaConf.load(CONF / "algo" / f"{algo}.yaml"))
    assert raw["name"] == algo
    assert raw["runner"] == {"class_name": "pipeline.runners.off_policy_runner:OffPolicyRunner"}
    cfg = train_cfg(algo)
    assert "name" not in cfg and "runner" not in cfg and "shaping" not in cfg
    assert (cfg["num_warmup_steps"], cfg["updates_per_step"]) == (1000, 1)
    cfg["algorithm"]["buffer_size"] = 64
    torch.manual_seed(0)
    alg = OffPolicyRunner(DummyVecEnv(num_envs=NUM_ENVS), bind(cfg, None)).alg
    linear = torch.nn.Linear
    actor = [(m.in_features, m.out_features) for m in alg.actor.mlp if isinstance(m, linear)]
    assert actor == [(26, 512), (512, 256), (256, 2 if algo == "td3" else 4)]
    assert isinstance(alg.critic, TwinCritic) and isinstance(alg.target_critic, TwinCritic)
    for critic in (alg.critic.q1, alg.critic.q2):
        assert [(m.in_features, m.out_features) for m in critic.mlp if isinstance(m, linear)] == [
            (28, 512),
            (512, 256),
            (256, 1),
        ]
        assert all(isinstance(m, torch.nn.Tanh) for m in critic.mlp if not isinstance(m, linear))
    assert not torch.equal(alg.critic.q1.mlp[0].weight, alg.critic.q2.mlp[0].weight)
    hyper = (alg.gamma, alg.tau, alg.learning_rate, alg.batch_size, alg.buffer.capacity)
    assert hyper == (0.99, 0.005, 3e-4, 32, 64)
    for opt in alg.optimizers():
        assert opt.param_groups[0]["betas"] == (0.9, 0.999) and opt.param_groups[0]["lr"] == 3e-4
    optimized = {id(p) for opt in alg.optimizers() for g in opt.param_groups for p in g["params"]}
    learned = {id(p) for m in alg.modules() for p in m.parameters()}
    assert optimized == learned  # every learned parameter is NaN-checked and has its learning rate set
    if algo == "td3":
        assert isinstance(alg, TD3) and (alg.policy_delay, alg.target_noise, alg.noise_clip) == (2, 0.2, 0.5)
        assert alg.noise.std == 0.1
    else:
        assert isinstance(alg, SAC) and isinstance(alg.actor, SquashedGaussianActor)
        assert alg.target_entropy == -2.0 and alg.alpha.item() == pytest.approx(0.2)
        assert len(alg.optimizers()) == 3 and alg.modules()[-1] is alg.temperature


def test_td3_tuned_preset_reaches_the_runner() -> None:
    # experiment=td3_tuned changes exactly two keys of conf/algo/td3.yaml; both must reach the runner, and
    # the runner must then take two critic steps per vector step (the actor one per policy_delay of them)
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(CONF), version_base=None):
        tuned = compose("config", overrides=["experiment=td3_tuned", "shaping=none"])
        plain = compose("config", overrides=["experiment=paper", "algo=td3", "shaping=none"])
    assert tuned.algo.name == "td3" and tuned.report.matrix.algo == ["td3"]
    assert (tuned.train.episodes, tuned.train.num_envs) == (plain.train.episodes, plain.train.num_envs)
    tuned_keys, plain_keys = (flatten(OmegaConf.to_container(c.algo)) for c in (tuned, plain))
    changed = {k for k, v in tuned_keys.items() if plain_keys.get(k) != v}
    assert changed == {"updates_per_step", "algorithm.noise.std"}
    cfg = build_train_cfg(tuned.algo, "td3")
    cfg["num_warmup_steps"] = 8
    cfg["actor"]["hidden_dims"] = cfg["critic"]["hidden_dims"] = [16, 16]
    cfg["algorithm"].update({"buffer_size": 64, "batch_size": 4})
    torch.manual_seed(0)
    runner = OffPolicyRunner(DummyVecEnv(num_envs=NUM_ENVS), bind(cfg, None), chunk_steps=7)
    assert runner.updates_per_step == 2 and runner.alg.noise.std == 0.2
    runner.advance()  # warm-up ends after 2 vector steps, 5 more follow
    # the first update comes on the vector step that reaches the warm-up (env_steps 8): 6 vector steps x 2
    assert runner.num_updates == 12 and runner.alg.num_critic_updates == 12


def test_bad_input_fails_with_one_sentence() -> None:
    with pytest.raises(ValueError, match="algorithm.policy_delay is 0; allowed: an integer >= 1"):
        small_runner("td3", policy_delay=0)
    with pytest.raises(ValueError, match="algorithm.noise_clip is -0.5; allowed: a number >= 0"):
        small_runner("td3", noise_clip=-0.5)
    with pytest.raises(ValueError, match="allowed: null"):
        small_runner("sac", noise={"type": "gaussian", "std": 0.1})
    with pytest.raises(ValueError, match="algorithm.init_alpha is 0.0; allowed: a number > 0"):
        small_runner("sac", init_alpha=0.0)
    with pytest.raises(ValueError, match="algo is 'sac'; allowed: 'td3'"):
        build_train_cfg(OmegaConf.load(CONF / "algo" / "sac.yaml"), "td3")


# ---------------------------------------------------------------------------------------------------
# The real env through the runner


@pytest.mark.parametrize("shaping", ["lyapunov", "lyapunov_value"])
@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_training_save_load_and_export(algo: str, shaping: str, tmp_path: pathlib.Path) -> None:
    log = EpisodeLog()
    runner = real_runner(algo, SHAPINGS[shaping], log=log)
    assert ("next_next_obs" in runner.alg.buffer.data) == (shaping == "lyapunov_value")
    with_losses = []
    for _ in range(6):  # as the train stage advances: one logged iteration per chunk
        runner.advance()
        with_losses += [runner.losses] if runner.losses else []
    assert runner.env_steps == 600 and runner.num_updates == (600 - 64) // NUM_ENVS + 1 and log.rows
    keys = {"critic", "actor"} | ({"temperature", "alpha"} if algo == "sac" else set())
    assert len(with_losses) == 6 and all(set(losses) == keys for losses in with_losses)
    assert all(math.isfinite(v) for losses in with_losses for v in losses.values())
    assert all(bool(torch.isfinite(p).all()) for m in runner.alg.modules() for p in m.parameters())

    # save/load round trip (weights_only) into a fresh runner built with another seed
    path = tmp_path / f"{algo}.pt"
    torch.save(runner.state(), path)
    other = real_runner(algo, SHAPINGS[shaping], seed=1)
    other.restore(torch.load(path, weights_only=True))
    assert (other.env_steps, other.num_updates, other.iteration) == (
        runner.env_steps, runner.num_updates, runner.iteration
    )
    names = ["actor", "critic", "target_critic"] + (["target_actor"] if algo == "td3" else ["temperature"])
    for name in names:
        a, b = getattr(runner.alg, name).state_dict(), getattr(other.alg, name).state_dict()
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    if algo == "td3":
        assert other.alg.num_critic_updates == runner.alg.num_critic_updates
    # The same batch and RNG state on both: the same losses and parameters (optimizer moments restored)
    batch = {k: v.clone() for k, v in runner.alg.buffer.sample().items()}
    results = []
    for alg in (runner.alg, other.alg):
        alg.buffer.sample = lambda batch=batch: batch
        torch.manual_seed(7)
        results.append((alg.update(), parameters(*alg.modules())))
    torch.testing.assert_close(results[0][0], results[1][0], rtol=0, atol=0)
    assert same(results[0][1], results[1][1])

    if shaping != "lyapunov":
        return
    # The deterministic policy: TorchScript equals eager, ONNX (dynamo) runs and agrees
    policy = copy.deepcopy(runner.alg.get_policy()).cpu().eval()
    obs = runner.env.get_observations()["policy"]
    scripted = torch.jit.script(policy)
    with torch.no_grad():
        eager = policy(obs)
        assert torch.equal(scripted(obs), eager)
    assert bool((eager.abs() <= 1.0).all()) and eager.shape == (NUM_ENVS, 2)
    torch.testing.assert_close(eager, runner.alg.act_inference(runner.env.get_observations()))
    onnx_path = tmp_path / "policy.onnx"
    export_onnx(policy, policy.mlp[0].in_features, onnx_path)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    (onnx_actions,) = session.run(["actions"], {"obs": obs.numpy()})
    np.testing.assert_allclose(onnx_actions, eager.numpy(), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_same_seed_same_losses(algo: str) -> None:
    def run() -> tuple[list[dict], dict[str, float], list[torch.Tensor]]:
        log = EpisodeLog()
        runner = real_runner(algo, SHAPINGS["lyapunov_value"], log=log)
        for _ in range(4):
            runner.advance()
        return [r[:-1] for r in log.rows], runner.losses, parameters(*runner.alg.modules())

    (records, losses, params), (records_again, losses_again, params_again) = run(), run()
    assert records and records == records_again and losses and losses == losses_again
    assert same(params, params_again)
