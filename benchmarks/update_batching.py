"""Would the update get cheaper per seed if seeds trained as one batch, or under bf16? (issue 23, items 1 and 3)

    python benchmarks/update_batching.py [--seeds 1 5 10 20] [--updates 200] [--ppo-steps 30000]

1. DDPG's update (paper networks 26-512-256, batch 32, Adam, Polyak), per seed: S lone `DDPG.update()` calls
   (the project's class, S instances) against one update of S seeds stacked along a leading dim (every layer one
   `baddbmm`, the per-seed losses summed so each seed's gradient is its own; Adam and Polyak are elementwise, so
   one fused step over the stacked tensors is S independent ones). Beside it, the parts that do not batch: a bare
   fused Adam step and the Polyak lerp over one seed's parameters, and the matmul work at this core's measured
   fp32 rate. If S stacked seeds cost little more than one, the update is overhead-bound and stacking pays.
2. PPO's update (rsl_rl through the train stage's runner, paper config) in fp32 and under
   `torch.autocast("cpu", dtype=torch.bfloat16)`, in the same process, alternating (train_profile.py's run).

One torch thread. Prints markdown tables; writes nothing.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package

from benchmarks import train_profile  # noqa: E402
from benchmarks.common import pin_threads  # noqa: E402
from pipeline.algorithms.ddpg import DDPG, Actor, Critic, ReplayBuffer  # noqa: E402

OBS, ACT, HIDDEN, BATCH = 26, 2, (512, 256), 32


def lone(seeds: int, updates: int) -> float:
    """ms per seed-update: `seeds` DDPG instances, each updated in turn."""
    algs = []
    for s in range(seeds):
        torch.manual_seed(s)
        buf = ReplayBuffer(10_000, BATCH, OBS, ACT, lookahead=False)
        n = 10_000
        buf.add(obs=torch.randn(n, OBS), actions=torch.rand(n, ACT) * 2 - 1, rewards=torch.randn(n),
                next_obs=torch.randn(n, OBS), terminated=(torch.rand(n) < 0.05).float(), dones=torch.zeros(n, 2))
        actor, critic = Actor(OBS, ACT, hidden_dims=HIDDEN), Critic(OBS, ACT, hidden_dims=HIDDEN)
        algs.append(DDPG(actor, critic, buf, num_envs=16))
    for alg in algs:
        for _ in range(10):
            alg.update()
    t = time.perf_counter()
    for _ in range(updates):
        for alg in algs:
            alg.update()
    return (time.perf_counter() - t) / (updates * seeds) * 1e3


def _stacked_layers(seeds: int, sizes: list[int]) -> list[torch.Tensor]:
    out = []
    for i, o in zip(sizes, sizes[1:]):
        out += [(torch.randn(seeds, i, o) / math.sqrt(i)).requires_grad_(), torch.zeros(seeds, 1, o).requires_grad_()]
    return out


def _mlp(x: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
    for k in range(0, len(params), 2):
        x = torch.baddbmm(params[k + 1], x, params[k])
        if k + 2 < len(params):
            x = torch.tanh(x)
    return x


def stacked(seeds: int, updates: int) -> float:
    """ms per seed-update: one update of `seeds` seeds stacked along a leading dim (DDPG's update, written with
    baddbmm: target, critic step, actor step with the critic frozen, Polyak)."""
    torch.manual_seed(0)
    actor = _stacked_layers(seeds, [OBS, *HIDDEN, ACT])
    critic = _stacked_layers(seeds, [OBS + ACT, *HIDDEN, 1])
    target = [p.detach().clone() for p in actor + critic]
    t_actor, t_critic = target[: len(actor)], target[len(actor):]
    opt_a = torch.optim.Adam(actor, lr=3e-4, fused=True)
    opt_c = torch.optim.Adam(critic, lr=3e-4, fused=True)
    n = 10_000
    data = torch.randn(seeds * n, 2 * OBS + ACT + 2)
    base = (torch.arange(seeds) * n).unsqueeze(1)

    def update() -> None:
        idx = torch.randint(n, (seeds, BATCH)) + base  # each seed samples its own buffer
        b = data.index_select(0, idx.view(-1)).view(seeds, BATCH, -1)
        obs, next_obs, act = b[..., :OBS], b[..., OBS:2 * OBS], b[..., 2 * OBS:2 * OBS + ACT]
        rew, term = b[..., -2], b[..., -1].gt(1.5).float()
        with torch.no_grad():
            next_q = _mlp(torch.cat((next_obs, torch.tanh(_mlp(next_obs, t_actor))), -1), t_critic).squeeze(-1)
        q = _mlp(torch.cat((obs, act), -1), critic).squeeze(-1)
        # per-seed mean, summed over seeds: seed k's gradient is its lone gradient
        loss = (q - (rew + 0.99 * (1 - term) * next_q)).pow(2).mean(-1).sum()
        opt_c.zero_grad(set_to_none=True)
        loss.backward()
        opt_c.step()
        for p in critic:
            p.requires_grad_(False)
        loss = -_mlp(torch.cat((obs, torch.tanh(_mlp(obs, actor))), -1), critic).squeeze(-1).mean(-1).sum()
        opt_a.zero_grad(set_to_none=True)
        loss.backward()
        opt_a.step()
        for p in critic:
            p.requires_grad_(True)
        with torch.no_grad():
            torch._foreach_lerp_(target, actor + critic, 0.005)

    for _ in range(10):
        update()
    t = time.perf_counter()
    for _ in range(updates):
        update()
    return (time.perf_counter() - t) / (updates * seeds) * 1e3


def parts(updates: int) -> dict[str, float]:
    """ms for one seed's share that stacking cannot remove: Adam + Polyak over its parameters, and its matmuls at
    this core's fp32 rate (a 512x256 matmul on 512 rows, measured here)."""
    actor, critic = Actor(OBS, ACT, hidden_dims=HIDDEN), Critic(OBS, ACT, hidden_dims=HIDDEN)
    params = [*actor.parameters(), *critic.parameters()]
    for p in params:
        p.grad = torch.randn_like(p)
    opt = torch.optim.Adam(params, lr=3e-4, fused=True)
    targets = [p.detach().clone() for p in params]
    t = time.perf_counter()
    for _ in range(updates):
        opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(targets, params, 0.005)
    adam = (time.perf_counter() - t) / updates * 1e3
    x, w = torch.randn(512, 512), torch.randn(512, 256)
    t = time.perf_counter()
    for _ in range(200):
        x @ w
    gflops = 2 * 512 * 512 * 256 / ((time.perf_counter() - t) / 200) / 1e9
    # multiply-adds of one update, batch B: target (actor + critic forward), critic forward + backward (x2), actor
    # forward + critic forward + critic input-backward + actor backward (x2)
    mac_a = sum(i * o for i, o in zip([OBS, *HIDDEN], [*HIDDEN, ACT]))
    mac_c = sum(i * o for i, o in zip([OBS + ACT, *HIDDEN], [*HIDDEN, 1]))
    flop = 2 * BATCH * (mac_a + mac_c + 3 * mac_c + mac_a + mac_c + mac_c + 2 * mac_a)
    return {"adam_polyak": adam, "gflops": gflops, "matmul": flop / (gflops * 1e9) * 1e3, "mflop": flop / 1e6}


def ppo(steps: int, rounds: int) -> dict[str, list[float]]:
    """PPO's ms per mini-batch update in fp32 and under bf16 autocast (train.precision, the runner's own
    update context), alternating rounds."""
    out: dict[str, list[float]] = {"fp32": [], "bf16": []}
    for _ in range(rounds):
        for mode in out:
            out[mode].append(train_profile.profile("ppo", steps, 16, [], precision=mode)["ms_per_update"])
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 5, 10, 20])
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--ppo-steps", type=int, default=30000)
    ap.add_argument("--ppo-rounds", type=int, default=2)
    args = ap.parse_args(argv)
    pin_threads(1)
    p = parts(args.updates)
    print(f"DDPG update, paper networks, batch {BATCH}, one torch thread: {p['mflop']:.0f} MFLOP per seed-update; "
          f"this core's fp32 matmul rate {p['gflops']:.0f} GFLOP/s\n")
    print("| seeds S | lone: ms / seed-update | stacked: ms / seed-update | stacked / lone |")
    print("|---:|---:|---:|---:|")
    for s in args.seeds:
        a, b = lone(s, max(args.updates // s, 10)), stacked(s, max(args.updates // s, 10))
        print(f"| {s} | {a:.2f} | {b:.2f} | {b / a:.2f} |")
    print(f"\nPer seed-update, what stacking cannot share: fused Adam + Polyak over one seed's parameters "
          f"{p['adam_polyak']:.2f} ms, its matmuls at the rate above {p['matmul']:.2f} ms.\n")
    r = ppo(args.ppo_steps, args.ppo_rounds)
    med = {k: statistics.median(v) for k, v in r.items()}
    print(f"PPO update (paper config, mini-batch 512), ms per mini-batch, {args.ppo_rounds} alternating rounds:\n")
    print("| precision | ms / update (each round) | median | vs fp32 |")
    print("|---|---|---:|---:|")
    for k, v in r.items():
        print(f"| {k} | {', '.join(f'{x:.1f}' for x in v)} | {med[k]:.1f} | {med['fp32'] / med[k]:.2f}x |")


if __name__ == "__main__":
    main()
