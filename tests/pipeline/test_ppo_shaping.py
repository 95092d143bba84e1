"""ShapedPPO under the runner's hold-back: GAE on shaped rewards by hand and against rsl_rl, the look-ahead step,
plain rsl_rl PPO shaped by the runner alone, OnPolicyRunner."""

from __future__ import annotations

import pathlib
from types import SimpleNamespace

import pytest
import torch
from dummy_env import DummyVecEnv, Taped
from omegaconf import OmegaConf
from rsl_rl.algorithms import PPO
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from envs.config import ConfigError
from pipeline.runners.train_cfg import bind, build_train_cfg
from pipeline.algorithms.ppo import ShapedPPO, gae
from pipeline.runners.on_policy import OnPolicyRunner
from pipeline.shaping import lyapunov, lyapunov_value

NUM_ENVS = 4
NUM_STEPS = 5
GAMMA = 0.5
LAM = 0.5
ETA = 0.4
CONF = pathlib.Path(__file__).parents[2] / "conf"


def make_runner(shaping: dict, num_steps: int = NUM_STEPS, **algorithm) -> OnPolicyRunner:
    """OnPolicyRunner with ShapedPPO from conf/algo/ppo.yaml, shrunk for tests, on a taped dummy env."""
    torch.manual_seed(0)
    cfg = build_train_cfg(OmegaConf.load(CONF / "algo" / "ppo.yaml"), "ppo")
    cfg["num_steps_per_env"] = num_steps
    cfg["algorithm"].update(num_mini_batches=2, num_learning_epochs=1, gamma=GAMMA, lam=LAM, **algorithm)
    return OnPolicyRunner(Taped(DummyVecEnv(num_envs=NUM_ENVS)), bind(cfg, shaping), log_dir=None, device="cpu")


def rollout(runner: OnPolicyRunner) -> dict[str, torch.Tensor]:
    """One rollout through runner.advance(), the update held off (the storage as compute_returns left it).

    Returns what the env gave: obs s_0 .. s_T (the first and every returned one), rewards, dones, time-outs and
    terminal observations of the T env steps.
    """
    first = runner.env.get_observations()["policy"]
    runner.env.steps.clear()
    update, runner.alg.update = runner.alg.update, dict
    runner.advance()
    runner.alg.update = update
    record = runner.env.record()
    record["obs"] = torch.cat((first[None], record["obs"]))
    return record


class StubCritic:
    """A feed-forward critic that returns fixed values."""

    def __init__(self, values: torch.Tensor) -> None:
        self.values = values

    def __call__(self, obs: TensorDict) -> torch.Tensor:
        return self.values

    def get_hidden_state(self) -> None:
        return None

    def reset(self, dones: torch.Tensor | None = None, hidden_state: None = None) -> None:
        pass


def test_gae_on_shaped_rewards_hand_computed() -> None:
    # Raw rewards of T + 1 = 3 steps (the last is look-ahead), env 1 done at t = 0
    raw = torch.tensor([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    dones = torch.tensor([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    values = torch.tensor([[0.5, 0.5], [1.0, 1.0], [2.0, 2.0]])  # V_0, V_1, V_2 (bootstrap)
    shaped = lyapunov(raw, dones, GAMMA, ETA)
    # r~_0 = 1 + 0.4 * (0.5 * 2 - 1) = 1.0 (env 1, done: 1 + 0.4 * (0 - 1) = 0.6)
    # r~_1 = 2 + 0.4 * (0.5 * 3 - 2) = 1.8
    torch.testing.assert_close(shaped, torch.tensor([[1.0, 0.6], [1.8, 1.8]]))
    advantages, returns = gae(shaped, values, dones[:2], GAMMA, LAM)
    # delta_1 = 1.8 + 0.5 * 2 - 1 = 1.8, A_1 = 1.8
    # env 0: delta_0 = 1.0 + 0.5 * 1 - 0.5 = 1.0, A_0 = 1.0 + 0.5 * 0.5 * 1.8 = 1.45
    # env 1: delta_0 = 0.6 - 0.5 = 0.1, A_0 = 0.1 (done: nothing from t = 1)
    torch.testing.assert_close(advantages, torch.tensor([[1.45, 0.1], [1.8, 1.8]]))
    # R_t = A_t + V_t
    torch.testing.assert_close(returns, torch.tensor([[1.95, 0.6], [2.8, 2.8]]))


def test_gae_matches_rsl_rl_compute_returns_on_its_storage() -> None:
    torch.manual_seed(1)
    num_steps = 6
    obs = TensorDict({"policy": torch.zeros(NUM_ENVS, 26)}, batch_size=[NUM_ENVS])
    storage = RolloutStorage("rl", NUM_ENVS, num_steps, obs, [2])
    raw = torch.randn(num_steps + 1, NUM_ENVS)
    dones = (torch.rand(num_steps + 1, NUM_ENVS) < 0.3).float()
    values = torch.randn(num_steps + 1, NUM_ENVS)
    shaped = lyapunov(raw, dones, GAMMA, ETA)
    for t in range(num_steps):
        transition = RolloutStorage.Transition()
        transition.observations = obs
        transition.actions = torch.zeros(NUM_ENVS, 2)
        transition.rewards = shaped[t]
        transition.dones = dones[t]
        transition.values = values[t].unsqueeze(-1)
        transition.actions_log_prob = torch.zeros(NUM_ENVS)
        transition.distribution_params = (torch.zeros(NUM_ENVS, 2), torch.ones(NUM_ENVS, 2))
        storage.add_transition(transition)
    # rsl_rl's own compute_returns, with a stub critic returning the bootstrap V_T
    stub = SimpleNamespace(
        storage=storage,
        critic=StubCritic(values[-1].unsqueeze(-1)),
        gamma=GAMMA,
        lam=LAM,
        normalize_advantage_per_mini_batch=True,
    )
    PPO.compute_returns(stub, obs)
    advantages, returns = gae(shaped, values, dones[:num_steps], GAMMA, LAM)
    torch.testing.assert_close(storage.returns.squeeze(-1), returns)
    torch.testing.assert_close(storage.advantages.squeeze(-1), advantages)


def test_shaped_ppo_stores_exactly_shaped_rewards_and_uses_the_last_step_as_look_ahead() -> None:
    runner = make_runner({"name": "lyapunov", "eta": ETA})
    assert isinstance(runner.alg, ShapedPPO)
    assert runner.alg.storage.num_transitions_per_env == NUM_STEPS - 1
    record = rollout(runner)
    raw, dones = record["rewards"], record["dones"]
    assert not record["time_outs"].any()
    expected = lyapunov(raw, dones, GAMMA, ETA)
    torch.testing.assert_close(runner.alg.storage.rewards.squeeze(-1), expected)
    # Env 0 collides at its 3rd step (t = 2): r~ = -1 + 0.4 * (0 - (-1)) = -0.6
    assert dones[2, 0] == 1.0 and raw[2, 0] == -1.0
    torch.testing.assert_close(runner.alg.storage.rewards[2, 0, 0], torch.tensor(-0.6))


def test_rsl_rl_ppo_itself_trains_on_the_runners_shaped_rewards() -> None:
    # rsl_rl's own PPO knows nothing of shaping: the runner's hold-back hands it r~_t
    shaping = {"name": "lyapunov", "eta": ETA}
    torch.manual_seed(0)
    cfg = build_train_cfg(OmegaConf.load(CONF / "algo" / "ppo.yaml"), "ppo")
    cfg["num_steps_per_env"] = NUM_STEPS
    cfg["algorithm"].pop("betas")
    cfg["algorithm"].update(class_name="rsl_rl.algorithms:PPO", num_mini_batches=2, num_learning_epochs=1,
                            gamma=GAMMA, lam=LAM)
    runner = OnPolicyRunner(Taped(DummyVecEnv(num_envs=NUM_ENVS)), bind(cfg, shaping), log_dir=None, device="cpu")
    assert type(runner.alg) is PPO and runner.alg.storage.num_transitions_per_env == NUM_STEPS - 1
    record = rollout(runner)
    assert not record["time_outs"].any()
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t) for the T - 1 stored steps
    expected = lyapunov(record["rewards"], record["dones"], GAMMA, ETA)
    torch.testing.assert_close(runner.alg.storage.rewards.squeeze(-1), expected)
    # a shaping of the critic's estimates needs a critic hook, which rsl_rl's PPO does not declare
    with pytest.raises(ConfigError, match=r"shaping.name = 'lyapunov_value' is invalid: .*rsl_rl.algorithms.ppo:PPO"):
        OnPolicyRunner.train_cfg({**cfg, "name": "ppo"}, {"name": "lyapunov_value", "eta": ETA}, NUM_ENVS)


def test_time_out_is_bootstrapped_from_the_terminal_observation() -> None:
    runner = make_runner({"name": "lyapunov", "eta": ETA}, num_steps=8)
    record = rollout(runner)
    raw, dones = record["rewards"], record["dones"]
    time_outs = record["time_outs"]
    # Envs 1-3 time out at their 6th step (t = 5)
    assert time_outs[5, 1:].all() and not time_outs[:5].any()
    with torch.no_grad():
        terminal = TensorDict({"policy": record["terminal_obs"][5]}, batch_size=[NUM_ENVS])
        terminal_values = runner.alg.critic(terminal).squeeze(-1)
    # r~_5 = (1 - eta) * r_5 (done) + gamma * V(s'_5)
    expected = (1 - ETA) * raw[5, 1:] + GAMMA * terminal_values[1:]
    torch.testing.assert_close(runner.alg.storage.rewards[5, 1:, 0], expected)
    torch.testing.assert_close(
        runner.alg.storage.rewards[:5].squeeze(-1), lyapunov(raw[:6], dones[:6], GAMMA, ETA)
    )


def test_lyapunov_value_feeds_shaped_critic_estimates_to_gae() -> None:
    runner = make_runner({"name": "lyapunov_value", "eta": ETA}, normalize_advantage_per_mini_batch=True)
    record = rollout(runner)
    raw, dones = record["rewards"], record["dones"]
    with torch.no_grad():
        obs = TensorDict({"policy": record["obs"]}, batch_size=[NUM_STEPS + 1, NUM_ENVS])
        values = runner.alg.critic(obs).squeeze(-1)  # V(s_0) .. V(s_T+1)
    # L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t), for t = 0..T; rewards unshaped
    shaped_values = lyapunov_value(values, dones, GAMMA, ETA)
    advantages, returns = gae(raw[:-1], shaped_values, dones[:-1], GAMMA, LAM)
    storage = runner.alg.storage
    torch.testing.assert_close(storage.rewards.squeeze(-1), raw[:-1])
    torch.testing.assert_close(storage.advantages.squeeze(-1), advantages)
    torch.testing.assert_close(storage.returns.squeeze(-1), returns)


@pytest.mark.parametrize("name", ["none", "lyapunov", "lyapunov_value", "potential"])
def test_learn_through_on_policy_runner(name: str, tmp_path: pathlib.Path) -> None:
    shaping = OmegaConf.load(CONF / "shaping" / f"{name}.yaml")
    runner = make_runner(shaping)
    assert runner.cfg["algorithm"]["class_name"] == "pipeline.algorithms.ppo:ShapedPPO"
    before = [p.clone() for p in runner.alg.actor.parameters()]
    runner.advance()
    runner.advance()
    after = list(runner.alg.actor.parameters())
    assert all(torch.isfinite(p).all() for p in after)
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
    assert runner.alg.optimizer.param_groups[0]["betas"] == (0.9, 0.999)
    assert runner.alg.learning_rate == 3e-4
    # The stage's checkpoint round trip (weights only)
    torch.save(runner.state(), tmp_path / "model.pt")
    other = make_runner(shaping)
    other.restore(torch.load(tmp_path / "model.pt", weights_only=True))
    for p, q in zip(runner.alg.actor.parameters(), other.alg.actor.parameters(), strict=True):
        torch.testing.assert_close(p, q)
    assert other.current_learning_iteration == runner.current_learning_iteration


def test_paper_networks() -> None:
    runner = make_runner({"name": "none"})
    actor = [m for m in runner.alg.actor.mlp]
    critic = [m for m in runner.alg.critic.mlp]
    linear = torch.nn.Linear
    assert [(m.in_features, m.out_features) for m in actor if isinstance(m, linear)] == [
        (26, 512),
        (512, 256),
        (256, 2),
    ]
    assert [(m.in_features, m.out_features) for m in critic if isinstance(m, linear)] == [
        (26, 512),
        (512, 256),
        (256, 1),
    ]
    assert isinstance(actor[-1], torch.nn.Tanh) and isinstance(critic[-1], linear)


def test_bad_configs_fail_with_one_sentence() -> None:
    algo = OmegaConf.load(CONF / "algo" / "ppo.yaml")
    algo.num_steps_per_env = 1
    with pytest.raises(ConfigError, match="algo.num_steps_per_env = 1 is invalid: must be an integer >= 2"):
        OnPolicyRunner.train_cfg(algo, {"name": "none"}, NUM_ENVS)
    with pytest.raises(ValueError, match="shaping.eta is 2"):
        bind(build_train_cfg(OmegaConf.load(CONF / "algo" / "ppo.yaml"), "ppo"), {"name": "lyapunov", "eta": 2})
    with pytest.raises(ValueError, match="algo is 'ddpg'; allowed: 'ppo'"):
        build_train_cfg(OmegaConf.load(CONF / "algo" / "ddpg.yaml"), "ppo")
