"""Training throughput and time-to-solve: our PPO / DDPG / TD3 / SAC (pipeline.train) vs Stable-Baselines3's
on the same world through our SB3 VecEnv adapter (envs/sb3.py), A/B interleaved, each run in its own subprocess.

    python benchmarks/train_vs_sb3.py [--quick] [--algos ppo ddpg td3 sac | all] [--repeats 3]
        [--solve-repeats [ALGO=]N ...] [--steps [ALGO=]N ...] [--cap [ALGO=]SECONDS ...]
        [--target 0.8] [--json out.json]

Per-algorithm settings take `ALGO=VALUE` (that algo) or a bare `VALUE` (every algo); the defaults are each
algo's row of ALGOS (budget 16,384 env steps; caps PPO 300 s, others 480 s; solve pairs PPO 3, others 1;
`--quick`: one pair, caps PPO 90 s, others 120 s). Explicit values win over `--quick`'s. The default
`--algos` are PPO and DDPG (TD3 and SAC each add 3 throughput pairs and a time-to-solve pair of up to
2 x 480 s); `--algos all` runs every row.

Two phases, each interleaved ours, SB3, ours, SB3, ... with seeds 0, 1, 2, ... (pair i: both sides seed i):
1. throughput: a fixed env-step budget, no evaluation. env-steps/s is taken over a window that skips the
   first update cycle (on-policy: one rollout + update; off-policy: the random warm-up), from timestamps
   the worker takes at the same point of each side's loop (after each on-policy update; every
   train.off_policy_chunk_steps = 64 off-policy vector steps, where our trainer hands back control). A
   profile of the same window splits the wall time into env, act, learn, backward, optimizer, logging and
   other, by timers wrapped around the libraries' own methods (exclusive: a nested timer is taken out of
   its parent).
2. time-to-solve: train until the deterministic policy's success rate, evaluated every `--eval-every` env
   steps (checked at those same timestamps) with `pipeline.evaluate.rollout` on the same seed and episodes
   for both sides, reaches `--target`, or until the side's wall-clock cap. The clock stops while
   evaluating; the time reported is training time from the first update cycle's start (start-up is its
   own column).

Whether an algorithm is on- or off-policy is read from our config (the runner conf/algo/<algo>.yaml names)
and must agree with its SB3 class. Hyper-parameters come from our composed config (conf/algo/*.yaml) and
are mapped onto SB3's arguments, so both sides train with the same numbers; the table written next to the
results lists both, and what SB3 cannot match exactly. Ours trains with `shaping=none` (SB3 has no
Lyapunov shaping) on its batched engine; SB3 steps the same 16 envs on the same engine through its VecEnv
adapter (`envs.sb3.Sb3NavVecEnv(envs.make(cfg, 16, "batched"))`, its fastest path: one batched step, SB3's
numpy arrays and infos). Writes the section "train" of reports/benchmarks.md.
"""

from __future__ import annotations

import time

_T_PROCESS = time.perf_counter()  # start-up is measured from here: imports count

import argparse
import importlib.util
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import Profile, command_line, emit, machine_line, pin_threads, write_section


from benchmarks.sb3_hparams import (  # noqa: E402  (the ours -> SB3 map; other scripts read ALGOS here)
    ALGOS,
    build_sb3,
    compose_cfg,
    on_policy,
    sb3_on_policy,
    shared_hparams,
)
from benchmarks.sb3_runs import check_algos, run_phase, worker_argv  # noqa: E402, F401  (time_to_solve)
from benchmarks.sb3_tables import (  # noqa: E402
    PROFILE_NOTE,
    SOLVE_NOTE,
    THROUGHPUT_NOTE,
    hparam_table,
    solve_table,
    throughput_tables,
)
from benchmarks.solve_clock import (  # noqa: E402
    PROFILE_OURS,
    PROFILE_SB3,
    PROFILE_SB3_LOOP,
    Clock,
    Stop,
    algorithm_profile,
    eval_seed,
    instrument,
)

# ----------------------------------------------------------------------------------------------------------
# Worker: one training run, timed (here: its start-up is measured from this script's first line)


def train_ours(a: argparse.Namespace) -> dict[str, Any]:
    """pipeline.train.run on our batched engine, stopped from inside its loop by budget, cap or target."""
    from pipeline import train

    tmp = Path(tempfile.mkdtemp(prefix="bench-ours-"))
    # one MLflow store for all runs of a benchmark invocation (as a user's project has one)
    store = a.store or tmp / "mlflow.db"
    cfg = compose_cfg(
        a.algo,
        [
            f"shaping={a.shaping}",
            f"seed={a.seed}",
            f"train.num_envs={a.num_envs}",
            "train.episodes=1000000000",
            "train.progress=false",
            f"train.torch_threads={a.threads}",
            f"artifacts_dir={tmp}",
            f"tracking.uri=sqlite:///{store}",
            *a.override,
        ],
    )
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=int(cfg.algo.get("num_warmup_steps", 0)))
    missing = instrument(prof, clock, [*PROFILE_OURS, *algorithm_profile(cfg, on_policy(cfg))])
    # our trainers hand control back once per update cycle (on-policy: an iteration; off-policy: a chunk of
    # vector steps): train.run calls on_advance before the first and after each

    def on_advance(trainer) -> None:
        if clock.t_begin is None:
            clock.begin()
            return
        clock.mark()
        clock.maybe_evaluate(trainer.policy)  # the same policy() the train loop hands to on_checkpoint
        if clock.stop_reason:
            raise Stop(clock.stop_reason)

    startup = None
    try:
        t0 = time.perf_counter()
        # checkpoints and MLflow logging as in any run (train.checkpoint_every episodes)
        train.run(cfg, on_advance=on_advance)
    except Stop:
        pass
    finally:
        startup = (clock.t_begin or t0) - _T_PROCESS
        prof.restore()
        shutil.rmtree(tmp, ignore_errors=True)
    return {**clock.result(), "startup_s": round(startup, 2), "not_instrumented": missing}


def train_sb3(a: argparse.Namespace) -> dict[str, Any]:
    """The algo's SB3 class on our VecEnv adapter, stopped by a callback (budget, cap, target)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    import envs
    from envs.sb3 import Sb3NavVecEnv

    spec = ALGOS[a.algo]
    cfg = compose_cfg(a.algo, [f"train.num_envs={a.num_envs}", *a.override])
    hp = shared_hparams(a.algo, cfg)
    # SB3's own loop kind; the parent checked it is our runner's (importing pipeline.train here would add
    # to SB3's start-up)
    on_pol = sb3_on_policy(spec.sb3)
    prof = Profile()
    clock = Clock(prof, a, cfg.env, warmup=hp.get("learning_starts", 0))
    learn = [("stable_baselines3", spec.sb3, "train", "learn")]
    missing = instrument(prof, clock, [*PROFILE_SB3, *PROFILE_SB3_LOOP[on_pol], *learn])
    venv = Sb3NavVecEnv(envs.make(cfg.env, a.num_envs, backend=a.sb3_backend, seed=a.seed))
    model = build_sb3(a.algo, hp, venv, a.seed)
    chunk = int(cfg.train.off_policy_chunk_steps)  # timestamps as often as our off-policy trainer hands back

    class Deterministic(torch.nn.Module):
        """obs [N, 26] -> SB3's deterministic actions, for pipeline.evaluate.rollout."""

        def __init__(self, policy):
            super().__init__()
            self.policy = policy

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.policy._predict(obs, deterministic=True)

    policy_fn = lambda: Deterministic(model.policy)

    class BenchCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.vector_steps = 0

        def _on_training_start(self) -> None:
            clock.begin()

        def _on_rollout_start(self) -> None:
            # on-policy: a rollout starts right after the previous update, where ours hands back control
            if on_pol and self.vector_steps > 0:
                clock.mark()
                clock.maybe_evaluate(policy_fn)

        def _on_step(self) -> bool:
            self.vector_steps += 1
            if not on_pol and self.vector_steps % chunk == 0:
                clock.mark()
                clock.maybe_evaluate(policy_fn)
            return clock.stop_reason is None

    try:
        model.learn(total_timesteps=10**12, callback=BenchCallback())
    finally:
        prof.restore()
        venv.close()
    startup = clock.t_begin - _T_PROCESS
    return {**clock.result(), "startup_s": round(startup, 2), "not_instrumented": missing}



def per_algo(ap: argparse.ArgumentParser, flag: str, values: list[str], defaults: dict, cast, low: float):
    """`--flag [ALGO=]VALUE ...` over the defaults: ALGO=VALUE sets that algo, a bare VALUE every algo."""
    out = dict(defaults)
    for item in values:
        name, sep, text = item.rpartition("=")
        if sep and name not in ALGOS:
            ap.error(f"{flag} {item}: unknown algo {name!r}; allowed: {', '.join(ALGOS)}")
        try:
            value = cast(text)
        except ValueError:
            value = None
        if value is None or not value >= low:
            ap.error(f"{flag} {item}: {text!r} is invalid; allowed: a number >= {low:g}, as [ALGO=]VALUE")
        for algo in [name] if sep else ALGOS:
            out[algo] = value
    return out


def per_algo_option(ap: argparse.ArgumentParser, flag: str, metavar: str, help_text: str) -> None:
    """A `--flag [ALGO=]VALUE ...` option (`per_algo` reads it over the defaults)."""
    ap.add_argument(flag, nargs="+", default=[], metavar=f"[ALGO=]{metavar}", help=help_text)


def algo_defaults(field: str) -> str:
    """Each algo's default from its row of ALGOS (`ppo=3, ddpg=1, ...`), for a --help text."""
    return ", ".join(f"{n}={getattr(s, field):g}" for n, s in ALGOS.items())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--algos",
        nargs="+",
        default=[n for n, s in ALGOS.items() if s.default],
        choices=[*ALGOS, "all"],
        help="algorithms to compare (all: every row of ALGOS)",
    )
    ap.add_argument("--repeats", type=int, help="throughput pairs per algo (default 3; --quick: 1)")
    per_algo_option(
        ap, "--solve-repeats", "N", f"time-to-solve pairs (default {algo_defaults('solve_repeats')}; "
        "--quick: 1; 0: skip); SB3's off-policy runs may take their whole cap",
    )
    ap.add_argument("--num-envs", type=int, default=16)
    per_algo_option(
        ap, "--steps", "N", f"throughput budget in env steps (default {algo_defaults('steps')}; "
        "PPO: 4 iterations of 16 envs)",
    )
    ap.add_argument(
        "--throughput-cap", type=float, default=120.0, help="wall-clock cap of a throughput run, s"
    )
    per_algo_option(
        ap, "--cap", "SECONDS", f"time-to-solve cap per run, s (default {algo_defaults('cap')}; --quick: "
        f"{algo_defaults('quick_cap')})",
    )
    ap.add_argument("--target", type=float, default=0.8, help="evaluated success rate to reach")
    ap.add_argument("--eval-every", type=int, default=8192, help="training env steps between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--eval-backend", default="batched", help="engine of the evaluations (both sides)")
    ap.add_argument("--shaping", default="none", help="our shaping (SB3 has none)")
    ap.add_argument("--sb3-backend", default="batched", help="engine under SB3's VecEnv adapter")
    ap.add_argument(
        "--override", action="append", default=[], help="extra Hydra override for both sides' config"
    )
    ap.add_argument(
        "--quick", action="store_true", help="1 pair per algo and phase, each algo's quick cap (see --cap)"
    )
    ap.add_argument("--json", type=Path, help="also write every run's raw result here")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    ap.add_argument("--inprocess", action="store_true", help="run the workers in this process (smoke tests)")
    ap.add_argument("--worker", choices=["ours", "sb3"], help=argparse.SUPPRESS)
    ap.add_argument("--store", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--algo", choices=list(ALGOS), help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--run-cap", type=float, help=argparse.SUPPRESS)  # one worker's wall-clock cap, s
    ap.add_argument("--max-env-steps", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)  # a worker's torch threads
    a = ap.parse_args(argv)
    if a.worker:
        pin_threads(a.threads)
        emit((train_ours if a.worker == "ours" else train_sb3)(a))
        return
    if importlib.util.find_spec("stable_baselines3") is None:
        raise SystemExit(
            "error: stable-baselines3 is not installed; allowed: install the bench extra "
            "(pip install -e '.[bench]') to compare against it."
        )
    # the table's defaults, then --quick's, then what the command line says
    a.algos = list(dict.fromkeys(n for x in a.algos for n in (ALGOS if x == "all" else [x])))
    solve_defaults = {n: 1 if a.quick else s.solve_repeats for n, s in ALGOS.items()}
    cap_defaults = {n: s.quick_cap if a.quick else s.cap for n, s in ALGOS.items()}
    a.solve_repeats = per_algo(ap, "--solve-repeats", a.solve_repeats, solve_defaults, int, 0)
    a.steps = per_algo(ap, "--steps", a.steps, {n: s.steps for n, s in ALGOS.items()}, int, 1)
    a.cap = per_algo(ap, "--cap", a.cap, cap_defaults, float, 0)
    if a.repeats is None:
        a.repeats = 1 if a.quick else 3
    a.on_policy = check_algos(a)
    labels = [ALGOS[x].label for x in a.algos]

    t0 = time.perf_counter()
    # one MLflow store for all our runs of this invocation, as a user's project has one
    store_dir = Path(tempfile.mkdtemp(prefix="bench-mlflow-"))
    solve_repeats = {x: a.solve_repeats[x] for x in a.algos}
    try:
        through = run_phase(a, "throughput", {x: a.repeats for x in a.algos}, store_dir / "mlflow.db", main)
        solve = {}
        if any(solve_repeats.values()):
            solve = run_phase(a, "solve", solve_repeats, store_dir / "mlflow.db", main)
    finally:
        shutil.rmtree(store_dir, ignore_errors=True)
    table, prof = throughput_tables(a, through)
    windows = "; ".join(
        f"{ALGOS[x].label}: " + ("after iteration 1" if a.on_policy[x] else "after the random warm-up")
        for x in a.algos
    )
    body = [
        f"## 2. Training: our {' / '.join(labels)} vs Stable-Baselines3 on the same world",
        "",
        f"Command: `{command_line()}` ({time.perf_counter() - t0:.0f} s)  ",
        f"Machine: {machine_line()}.",
        "",
        (
            "Same hyper-parameters on both sides (read from conf/algo/*.yaml and mapped onto SB3's "
            "arguments); nothing tuned for either:"
        ),
        "",
        hparam_table(a),
        "",
        f"### Throughput ({a.repeats} interleaved pair(s) per algo, seeds 0..{a.repeats - 1})",
        "",
        THROUGHPUT_NOTE.format(
            windows=windows, budgets=" / ".join(f"{a.steps[x]:,} ({ALGOS[x].label})" for x in a.algos)
        ),
        "",
        table,
        "",
        PROFILE_NOTE,
        "",
        prof,
        "",
    ]
    if solve:
        body += [
            (
                f"### Time to {a.target:.0%} evaluated success "
                f"({', '.join(f'{solve_repeats[x]} {ALGOS[x].label}' for x in a.algos)} interleaved pair(s))"
            ),
            "",
            SOLVE_NOTE.format(
                target=a.target,
                episodes=a.eval_episodes,
                backend=a.eval_backend,
                seed=eval_seed(),
                every=a.eval_every,
                caps=", ".join(f"{ALGOS[x].label} {a.cap[x]:.0f} s" for x in a.algos),
            ),
            "",
            solve_table(a, solve),
            "",
        ]
    text = "\n".join(body)
    print(text)
    if a.json:
        a.json.write_text(json.dumps({"throughput": through, "solve": solve}, indent=1))
    if not a.no_write:
        write_section("train", text, a.report)


if __name__ == "__main__":
    main()
