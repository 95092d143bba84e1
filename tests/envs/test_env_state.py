"""An env's checkpoint state: restored into another env (another seed), it steps exactly as the original."""

from __future__ import annotations

import pytest
import torch

import envs
from envs.config import ConfigError, load_env_cfg


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
# stage 4's obstacles run on the world clock (never reset): the state must carry it too
@pytest.mark.parametrize("world", ["turtlebot3_stage2", "randomized", "turtlebot3_stage3", "turtlebot3_stage4"])
def test_a_restored_env_steps_as_the_original(world: str, backend: str) -> None:
    cfg = load_env_cfg(world)
    original, restored = envs.make(cfg, 3, backend, seed=1), envs.make(cfg, 3, backend, seed=2)
    gen = torch.Generator().manual_seed(0)
    ended = 0
    for _ in range(30):  # into the episodes: poses, goals, counters (and layouts, moving obstacles) move on
        ended += int(original.step(torch.rand(3, 2, generator=gen) * 2 - 1)[2].sum())
    restored.set_state(original.state())
    for _ in range(150):  # through resets: goals, spawns and layouts drawn from the restored generators
        actions = torch.rand(3, 2, generator=gen) * 2 - 1
        (obs, rew, done, _), (obs2, rew2, done2, _) = original.step(actions), restored.step(actions)
        assert torch.equal(obs["policy"], obs2["policy"]) and torch.equal(rew, rew2) and torch.equal(done, done2)
        ended += int(done.sum())
    assert ended > 0
    if hasattr(original, "close"):
        original.close(), restored.close()


def test_an_env_stepped_in_inference_mode_takes_a_state() -> None:
    # rsl_rl's rollout and the gym / SB3 adapters step the env under torch.inference_mode
    cfg = load_env_cfg()
    original, restored = envs.make(cfg, 2, seed=1), envs.make(cfg, 2, seed=2)
    with torch.inference_mode():
        restored.step(torch.zeros(2, 2))
    restored.set_state(original.state())
    actions = torch.full((2, 2), 0.5)
    assert torch.equal(original.step(actions)[0]["policy"], restored.step(actions)[0]["policy"])


def test_a_state_of_another_size_is_refused_in_one_sentence() -> None:
    cfg = load_env_cfg()
    state = envs.make(cfg, 3, seed=0).state()
    with pytest.raises(ConfigError, match=r"checkpoint env state = 'pose \(3, 3\)' is invalid: must have shape \(2, 3\)"):
        envs.make(cfg, 2, seed=0).set_state(state)


def test_a_state_without_the_world_clock_is_refused_in_one_sentence() -> None:
    # a checkpoint written before env.obstacles motions had a world clock
    cfg = load_env_cfg("turtlebot3_stage4")
    state = envs.make(cfg, 2, seed=0).state()
    del state["world_steps"]
    with pytest.raises(ConfigError, match=r"^checkpoint env state = \[.*\] is invalid: lacks world_steps \(written "
                                          r"by an older lyapnav\)\.$"):
        envs.make(cfg, 2, seed=0).set_state(state)
