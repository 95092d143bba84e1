"""train.precision: bf16 runs the updates under autocast, leaving weights, optimizer state and acting in float32."""

from __future__ import annotations

import math

import pytest
import torch

import envs
from pipeline import params
from pipeline.precision import update_context
from pipeline.recorder import EpisodeLog, EpisodeRecorder
from pipeline.train import runner_class


def test_the_update_context_lowers_matmuls_only_for_bf16():
    layer, x = torch.nn.Linear(4, 3), torch.randn(2, 4)
    with update_context("fp32", "cpu"):
        assert layer(x).dtype == torch.float32
    with update_context("bf16", "cpu"):
        assert layer(x).dtype == torch.bfloat16
    assert layer.weight.dtype == torch.float32


ADVANCES = {"ppo": 1, "ddpg": 2}
"""Advances to the first updates: PPO updates after its first rollout, DDPG once its 64-step warm-up is over."""


def weights(runner) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for m in runner.modules() for p in m.parameters()])


def trained(algo: str, precision: str):
    """(a smoke-config runner of `algo`, seed 0, after its first updates; its weights before them)."""
    cfg = params.config(["experiment=smoke", f"algo={algo}", f"train.precision={precision}"])
    torch.manual_seed(0)
    env = envs.make(cfg.env, int(cfg.train.num_envs), backend=cfg.backend, seed=0)
    runner = runner_class(cfg).for_stage(EpisodeRecorder(env, EpisodeLog()), cfg, "cpu")
    start = weights(runner)
    for _ in range(ADVANCES[algo]):
        runner.advance()
    return runner, start


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_bf16_updates_train_float32_weights_close_to_fp32(algo):
    (fp32, start), (again, _), (bf16, start_bf16) = (trained(algo, p) for p in ("fp32", "fp32", "bf16"))
    assert bf16.precision == "bf16" and fp32.precision == "fp32"
    assert torch.equal(start, start_bf16)  # the same seed builds the same networks whatever the precision
    flat = {"fp32": weights(fp32), "again": weights(again), "bf16": weights(bf16)}
    # the weights and Adam's moments stay float32: autocast changes the products' inputs, not the parameters
    for m in bf16.modules():
        assert all(p.dtype == torch.float32 for p in m.parameters())
    for opt in bf16.optimizers():
        assert all(v.dtype == torch.float32 for s in opt.state.values() for v in s.values() if v.is_floating_point())
    assert bf16.losses and all(math.isfinite(v) for v in bf16.losses.values())
    # fp32 is the code it always was: the same seed gives the same weights, bit for bit
    assert torch.equal(flat["fp32"], flat["again"])
    # bf16 did lower the updates (the weights moved differently), but by rounding only: from the same start and
    # the same first rollout its updates point the way fp32's do. Not closer: Adam's first steps are ~lr * sign(g),
    # so a gradient component near 0 that rounding flips moves its weight the full step the other way.
    step, step_bf16 = flat["fp32"] - start, flat["bf16"] - start
    cosine = torch.nn.functional.cosine_similarity(step, step_bf16, dim=0)
    print(f"{algo}: |fp32 step| {step.norm():.4g}, |bf16 - fp32| {(step_bf16 - step).norm():.4g}, cos {cosine:.4f}")
    assert not torch.equal(step, step_bf16)
    assert cosine > 0.9
