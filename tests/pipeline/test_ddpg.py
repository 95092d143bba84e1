"""DDPG and OffPolicyRunner: TD target and Polyak by hand, the runner's held-back shaping, checkpoint state,
determinism."""

from __future__ import annotations

import pathlib

import pytest
import torch
from dummy_env import DummyVecEnv, Taped
from omegaconf import OmegaConf

from pipeline.runners.train_cfg import bind, build_train_cfg
from pipeline.algorithms.ddpg import DDPG
from pipeline.policy_io import export_policy
from pipeline.recorder import EpisodeLog, EpisodeRecorder
from pipeline.runners import OffPolicyRunner

NUM_ENVS = 4
GAMMA = 0.5
ETA = 0.4
CONF = pathlib.Path(__file__).parents[2] / "conf"


def make_runner(
    shaping: dict | None = None, seed: int = 0, env=None, chunk_steps: int = 1, **algorithm
) -> OffPolicyRunner:
    """OffPolicyRunner with DDPG from conf/algo/ddpg.yaml, shrunk for tests, advancing chunk_steps vector steps."""
    torch.manual_seed(seed)
    cfg = build_train_cfg(OmegaConf.load(CONF / "algo" / "ddpg.yaml"), "ddpg")
    cfg["num_warmup_steps"] = 8
    cfg["actor"]["hidden_dims"] = [16, 16]
    cfg["critic"]["hidden_dims"] = [16, 16]
    cfg["algorithm"].update({"buffer_size": 64, "batch_size": 4, "gamma": GAMMA, **algorithm})
    return OffPolicyRunner(env or DummyVecEnv(num_envs=NUM_ENVS), bind(cfg, shaping), chunk_steps=chunk_steps)


def constant_critics(alg: DDPG, online: float, target: float) -> None:
    """Make Q(s, a) = online and Q'(s, a) = target for every input (first layers zero, output bias)."""
    with torch.no_grad():
        for critic, value in ((alg.critic, online), (alg.target_critic, target)):
            for p in critic.parameters():
                p.zero_()
            critic.mlp[-1].bias.fill_(value)


def fixed_batch(lookahead: bool) -> dict[str, torch.Tensor]:
    """Three transitions: plain, collision (terminated), time-out (done, not terminated)."""
    batch = {
        "obs": torch.zeros(3, 26),
        "actions": torch.zeros(3, 2),
        "rewards": torch.tensor([1.0, 2.0, 0.0]),
        "next_obs": torch.zeros(3, 26),
        "terminated": torch.tensor([0.0, 1.0, 0.0]),
        "dones": torch.tensor([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]]),
    }
    if lookahead:
        batch["next_next_obs"] = torch.zeros(3, 26)
    return batch


def test_td_target_hand_computed() -> None:
    alg = make_runner().alg
    constant_critics(alg, online=1.0, target=4.0)
    alg.buffer.sample = lambda: fixed_batch(lookahead=False)
    losses = alg.update()
    # y = r + gamma * (1 - terminated) * Q' = [1 + 0.5 * 4, 2 + 0, 0 + 0.5 * 4] = [3, 2, 2]
    # critic loss = mean (Q - y)^2 = ((1 - 3)^2 + (1 - 2)^2 + (1 - 2)^2) / 3 = 2.0
    torch.testing.assert_close(losses["critic"], torch.tensor(2.0))


def test_td_target_with_lyapunov_value_hand_computed() -> None:
    alg = make_runner({"name": "lyapunov_value", "eta": ETA}).alg
    assert "next_next_obs" in alg.buffer.data
    constant_critics(alg, online=1.0, target=4.0)
    alg.buffer.sample = lambda: fixed_batch(lookahead=True)
    losses = alg.update()
    # L_t = Q + eta * (gamma * (1 - d_t) * Q'_1 - Q)
    # L_{t+1} = Q'_1 + eta * (gamma * (1 - d'_t) * Q'_2 - Q'_1)
    # plain:     L_t = 1 + 0.4 * (2 - 1) = 1.4, L_{t+1} = 4 + 0.4 * (2 - 4) = 3.2, y = 1 + 1.6 = 2.6 -> 1.44
    # collision: L_t = 1 + 0.4 * (0 - 1) = 0.6, y = 2 -> 1.96
    # time-out:  L_t = 0.6, L_{t+1} = 4 + 0.4 * (0 - 4) = 2.4, y = 0 + 0.5 * 2.4 = 1.2 -> 0.36
    # critic loss = (1.44 + 1.96 + 0.36) / 3
    torch.testing.assert_close(losses["critic"], torch.tensor(3.76 / 3))


def test_polyak_update_hand_computed() -> None:
    alg = make_runner(tau=0.25, learning_rate=0.0).alg
    with torch.no_grad():
        for p in [*alg.actor.parameters(), *alg.critic.parameters()]:
            p.fill_(1.0)
        for p in [*alg.target_actor.parameters(), *alg.target_critic.parameters()]:
            p.fill_(2.0)
    alg.buffer.sample = lambda: fixed_batch(lookahead=False)
    alg.update()
    # theta' <- theta' + tau * (theta - theta') = 2 + 0.25 * (1 - 2) = 1.75 (lr = 0 keeps theta = 1)
    for p in [*alg.target_actor.parameters(), *alg.target_critic.parameters()]:
        torch.testing.assert_close(p, torch.full_like(p, 1.75))
    for p in alg.actor.parameters():
        torch.testing.assert_close(p, torch.ones_like(p))


def test_transitions_are_stored_one_step_late_with_exact_lyapunov_rewards() -> None:
    env = Taped(DummyVecEnv(
        num_envs=NUM_ENVS, max_episode_length=2, collision_env=0, collision_step=1, goal_env=None
    ))
    runner = make_runner({"name": "lyapunov", "eta": ETA}, env=env, chunk_steps=3)
    runner.advance()
    # Step 0 stored after step 1, step 1 after step 2: 2 * NUM_ENVS transitions, step 2 still held back
    assert runner.alg.buffer.size == 2 * NUM_ENVS
    (_, r0, d0, _), (_, r1, d1, x1), (obs, r2, _, _) = env.steps
    data = runner.alg.buffer.data
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t); env 0 collides every 1st step, envs 1-3 time out
    assert d0.tolist() == [True, False, False, False] and d1.tolist() == [True, True, True, True]
    torch.testing.assert_close(data["rewards"][:NUM_ENVS], r0 + ETA * (GAMMA * r1 * (1 - d0.float()) - r0))
    torch.testing.assert_close(
        data["rewards"][NUM_ENVS : 2 * NUM_ENVS], r1 + ETA * (GAMMA * r2 * (1 - d1.float()) - r1)
    )
    # Collision terminates, time-out does not; a time-out's s' is the observation before the reset
    assert data["terminated"][:NUM_ENVS].tolist() == [1.0, 0.0, 0.0, 0.0]
    assert data["terminated"][NUM_ENVS : 2 * NUM_ENVS].tolist() == [1.0, 0.0, 0.0, 0.0]
    torch.testing.assert_close(data["next_obs"][NUM_ENVS + 1 : 2 * NUM_ENVS], x1["terminal_obs"][1:])
    assert not torch.equal(x1["terminal_obs"][1:], env.steps[1][0]["policy"][1:])


def test_goal_respawn_goes_on_from_the_new_goal() -> None:
    env = Taped(DummyVecEnv(num_envs=NUM_ENVS, goal_env=1, goal_step=1, collision_env=None))
    runner = make_runner({"name": "none"}, env=env, chunk_steps=2)
    runner.advance()
    goal_step_obs, _, _, extras = env.steps[0]
    assert extras["goal_reached"][1]
    # The goal step's s' is the returned observation (distance to the new goal), not the pre-respawn one
    next_obs = runner.alg.buffer.data["next_obs"][1]
    torch.testing.assert_close(next_obs, goal_step_obs["policy"][1])
    assert next_obs[25] - extras["terminal_obs"][1, 25] == pytest.approx(0.5)
    assert runner.alg.buffer.data["terminated"][1] == 0.0


def test_a_chunk_is_its_vector_steps_and_episodes_reach_the_recorder() -> None:
    log = EpisodeLog()
    runner = make_runner(env=EpisodeRecorder(DummyVecEnv(num_envs=NUM_ENVS), log), chunk_steps=5)
    runner.advance()
    assert runner.env_steps == 5 * NUM_ENVS and runner.iteration == 1
    # warm-up is 8 env steps (2 vector steps): updates on vector steps 2..5
    assert runner.num_updates == 4 and set(runner.losses) == {"critic", "actor"}
    # Env 0 collides at its 3rd step, env 1 reaches a goal at its 2nd (and goes on); nothing times out by 5
    assert [(r[3], r[5]) for r in log.rows] == [(3, 1)] and log.env_steps == 20


def test_checkpoint_state_round_trip(tmp_path: pathlib.Path) -> None:
    runner = make_runner({"name": "lyapunov", "eta": ETA}, noise={"type": "ou", "sigma": 0.3}, chunk_steps=15)
    runner.advance()
    path = tmp_path / "ddpg.pt"
    torch.save(runner.state(), path)
    other = make_runner({"name": "lyapunov", "eta": ETA}, noise={"type": "ou", "sigma": 0.3}, seed=1)
    other.restore(torch.load(path, weights_only=True))
    assert (other.env_steps, other.num_updates, other.iteration) == (
        runner.env_steps, runner.num_updates, runner.iteration
    )
    torch.testing.assert_close(other.alg.noise.x, runner.alg.noise.x)
    for name in ("actor", "critic", "target_actor", "target_critic"):
        for a, b in zip(
            getattr(runner.alg, name).state_dict().values(),
            getattr(other.alg, name).state_dict().values(),
            strict=True,
        ):
            torch.testing.assert_close(a, b)
    # Same batch on both: same losses and parameters (optimizer moments restored)
    for alg in (runner.alg, other.alg):
        alg.buffer.sample = lambda: fixed_batch(lookahead=False)
    losses, other_losses = runner.alg.update(), other.alg.update()
    torch.testing.assert_close(losses, other_losses)
    for a, b in zip(runner.alg.actor.parameters(), other.alg.actor.parameters(), strict=True):
        torch.testing.assert_close(a, b)


def test_same_seed_same_numbers() -> None:
    def run() -> tuple[list[tuple], dict[str, float], list[torch.Tensor]]:
        log = EpisodeLog()
        env = EpisodeRecorder(DummyVecEnv(num_envs=NUM_ENVS), log)
        runner = make_runner({"name": "lyapunov", "eta": ETA}, env=env, chunk_steps=4)
        for _ in range(3):
            runner.advance()
        return [r[:-1] for r in log.rows], runner.losses, [p.detach().clone() for p in runner.alg.critic.parameters()]

    (records, losses, params), (records_again, losses_again, params_again) = run(), run()
    assert records and records == records_again and losses and losses == losses_again
    for a, b in zip(params, params_again, strict=True):
        assert torch.equal(a, b)


def test_paper_networks_and_export(tmp_path: pathlib.Path) -> None:
    torch.manual_seed(0)
    cfg = build_train_cfg(OmegaConf.load(CONF / "algo" / "ddpg.yaml"), "ddpg")
    cfg["algorithm"]["buffer_size"] = 64
    runner = OffPolicyRunner(DummyVecEnv(num_envs=NUM_ENVS), bind(cfg, {"name": "none"}))
    linear = torch.nn.Linear
    actor = [(m.in_features, m.out_features) for m in runner.alg.actor.mlp if isinstance(m, linear)]
    critic = [(m.in_features, m.out_features) for m in runner.alg.critic.mlp if isinstance(m, linear)]
    assert actor == [(26, 512), (512, 256), (256, 2)] and critic == [(28, 512), (512, 256), (256, 1)]
    assert runner.alg.batch_size == 32 and runner.alg.actor_optimizer.param_groups[0]["betas"] == (0.9, 0.999)
    export_policy(runner.policy(), 26, tmp_path)
    policy = torch.jit.load(str(tmp_path / "policy.pt"))
    obs = runner.env.get_observations()
    torch.testing.assert_close(policy(obs["policy"]), runner.alg.act_inference(obs))


def test_bad_input_fails_with_one_sentence() -> None:
    with pytest.raises(ValueError, match="algorithm.noise.type is 'pink'; allowed: gaussian, ou"):
        make_runner(noise={"type": "pink"})
    with pytest.raises(ValueError, match=r"algorithm.noise has \['sigma'\] for type 'gaussian'"):
        make_runner(noise={"type": "gaussian", "sigma": 0.1})
    with pytest.raises(ValueError, match="algorithm.buffer_size is 2 with batch_size 4"):
        make_runner(buffer_size=2)
    with pytest.raises(ValueError, match="shaping.name is 'lyap'"):
        make_runner({"name": "lyap"})
