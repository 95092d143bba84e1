"""The clock of benchmarks/train_vs_sb3.py's workers: training time (evaluation excluded), env-step counts,
timestamps and evaluations of one run, stopped from inside its loop, and the profile rows that split its
wall time into env, act, learn, backward, optimizer and logging."""

from __future__ import annotations

import argparse
import importlib.util
import time
from typing import Any

from benchmarks.common import Profile


CATEGORIES = ("env", "act", "learn", "backward", "optimizer", "logging")


def eval_seed() -> int:
    """The evaluate stage's first seed of its origin episodes (conf/config.yaml): a range no training run uses."""
    from pipeline import params

    return int(params.config([]).evaluate.starts.origin.seed_offset)


# Where each side's time goes: (module, class or None for a module attribute, method, category).
# Ours: these rows, plus the methods below of the algorithm class conf/algo/<algo>.yaml names.
PROFILE_OURS = [
    ("envs.nav_env", "NavVecEnv", "step_tensors", "env"),
    ("pipeline.recorder", "EpisodeRecorder", "step", "logging"),
    ("pipeline.tracking", "Tracker", "metrics", "logging"),
    ("pipeline.tracking", "Tracker", "flush", "logging"),
    ("pipeline.checkpoint", None, "write", "logging"),
    ("pipeline.runners.holdback", "HoldBack", "push", "act"),  # the runners' shaping layer
]
# methods of our algorithm class (algorithm.class_name) per loop kind: on-policy (True) / off-policy (False)
ALGORITHM_METHODS = {
    True: [("act", "act"), ("process_env_step", "act"), ("compute_returns", "learn"), ("update", "learn")],
    False: [("act", "act"), ("act_random", "act"), ("store", "act"), ("update", "learn")],
}
# SB3: these rows, the loop kind's rows below, and the SB3 class's own `train` (learn)
PROFILE_SB3 = [
    ("envs.nav_env", "NavVecEnv", "step_tensors", "env"),
    # the adapter's own share: numpy arrays, SB3's infos and Monitor's episode records
    ("envs.sb3", "Sb3NavVecEnv", "step_wait", "env"),
    ("stable_baselines3.common.logger", "Logger", "record", "logging"),
    ("stable_baselines3.common.logger", "Logger", "dump", "logging"),
    ("stable_baselines3.common.base_class", "BaseAlgorithm", "_update_info_buffer", "logging"),
]
PROFILE_SB3_LOOP = {
    True: [
        ("stable_baselines3.common.policies", "ActorCriticPolicy", "forward", "act"),
        ("stable_baselines3.common.buffers", "RolloutBuffer", "add", "act"),
        ("stable_baselines3.common.buffers", "RolloutBuffer", "compute_returns_and_advantage", "learn"),
    ],
    False: [
        ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_sample_action", "act"),
        ("stable_baselines3.common.off_policy_algorithm", "OffPolicyAlgorithm", "_store_transition", "act"),
    ],
}
PROFILE_TORCH = [("torch", "Tensor", "backward", "backward"), ("torch.optim", "Adam", "step", "optimizer")]



# ----------------------------------------------------------------------------------------------------------
# Worker: one training run, timed


class Stop(Exception):
    """Ends a run from inside its training loop (budget, cap or target reached)."""


class Clock:
    """Training time (evaluation excluded), env-step counts, timestamps ("marks") and evaluations of a run."""

    def __init__(self, prof: Profile, a: argparse.Namespace, env_cfg, warmup: int):
        self.prof, self.a, self.env_cfg, self.warmup = prof, a, env_cfg, warmup
        self.eval_seed = eval_seed()
        self.env_steps = self.episodes = 0
        self.t_begin: float | None = None
        self.eval_time = 0.0
        self.eval_cpu = 0.0  # CPU seconds of evaluations inside the throughput window
        self.marks: list[tuple[float, int, int]] = []
        # (train time, env steps, CPU time) where throughput starts
        self.window: tuple[float, int, float] | None = None
        self.cpu_last = 0.0
        self.evals: list[tuple[float, int, int, float]] = []
        self.next_eval = a.eval_every  # env steps
        self.stop_reason: str | None = None

    def begin(self) -> None:
        self.t_begin = time.perf_counter()
        self.marks.append((0.0, self.env_steps, self.episodes))

    def train_time(self) -> float:
        return time.perf_counter() - self.t_begin - self.eval_time

    def mark(self) -> None:
        """A timestamp at the end of an update cycle; opens the throughput window; checks budget and cap."""
        t = self.train_time()
        self.marks.append((t, self.env_steps, self.episodes))
        # CPU seconds of this process: less sensitive than wall time to other processes on the machine
        self.cpu_last = time.process_time()
        if self.window is None and self.env_steps >= self.warmup:
            self.window = (t, self.env_steps, self.cpu_last)
            self.prof.reset()
        if self.stop_reason is None and self.env_steps >= self.a.max_env_steps:
            self.stop_reason = "budget"
        if self.stop_reason is None and t >= self.a.run_cap:
            self.stop_reason = "cap"

    def evaluate(self, policy_fn) -> None:
        """Success rate of the deterministic policy on the fixed evaluation episodes, clock stopped."""
        from pipeline.evaluate import metrics, rollout

        t = self.train_time()
        t0, cpu0 = time.perf_counter(), time.process_time()
        self.prof.paused = True
        try:
            r, _ = rollout(
                policy_fn(), self.env_cfg, self.a.eval_episodes, self.eval_seed, backend=self.a.eval_backend
            )
            success = metrics(r, float(self.env_cfg.control_dt), float(self.env_cfg.goal.reach_distance))
        finally:
            self.prof.paused = False
            self.eval_time += time.perf_counter() - t0
            if self.window is not None:
                self.eval_cpu += time.process_time() - cpu0
        rate = success["eval/success_rate"]
        self.evals.append((round(t, 2), self.env_steps, self.episodes, rate))
        if self.stop_reason is None and rate >= self.a.target:
            self.stop_reason = "reached"
        self.next_eval = (self.env_steps // self.a.eval_every + 1) * self.a.eval_every

    def maybe_evaluate(self, policy_fn) -> None:
        # one schedule in env steps for both sides: an episode-based one would favour shorter episodes
        if self.a.eval_every > 0 and self.env_steps >= self.next_eval:
            self.evaluate(policy_fn)

    def result(self) -> dict[str, Any]:
        last_t, last_steps, _ = self.marks[-1]
        out: dict[str, Any] = {
            "marks": len(self.marks),
            "train_time_s": round(last_t, 2),
            "env_steps": last_steps,
            "episodes": self.episodes,
            "stop": self.stop_reason,
            "evals": self.evals,
            "eval_time_s": round(self.eval_time, 2),
        }
        if self.window is not None and last_t > self.window[0]:
            wall, steps = last_t - self.window[0], last_steps - self.window[1]
            cpu = self.cpu_last - self.window[2] - self.eval_cpu
            out.update(
                steps_per_s=steps / wall,
                steps_per_cpu_s=steps / cpu,
                window_s=round(wall, 2),
                window_env_steps=steps,
                profile=self.prof.shares(wall, CATEGORIES),
            )
        reached = next((e for e in self.evals if e[3] >= self.a.target), None)
        out["reached"] = (
            None
            if reached is None
            else {"t": reached[0], "env_steps": reached[1], "episodes": reached[2], "success": reached[3]}
        )
        return out


def instrument(prof: Profile, clock: Clock, table: list[tuple[str, str | None, str, str]]) -> list[str]:
    """Wrap the profiled methods; count training env steps and episodes at the one engine step both sides
    take, NavVecEnv.step_tensors (rsl_rl's runners reach it through NavVecEnv.step, SB3 through its VecEnv
    adapter)."""
    from envs.nav_env import NavVecEnv

    vec_step = NavVecEnv.step_tensors

    def counted_step(self, actions):
        out = vec_step(self, actions)
        if not prof.paused:
            clock.env_steps += self.num_envs
            clock.episodes += int(out[2].sum())
        return out

    prof.patch(NavVecEnv, "step_tensors", counted_step)
    missing = []
    for module, owner, attr, category in [*table, *PROFILE_TORCH]:
        mod = importlib.import_module(module)
        target = getattr(mod, owner) if owner else mod
        if not prof.wrap(target, attr, category):
            missing.append(f"{module}.{owner or ''}.{attr}")
    return missing

def algorithm_profile(cfg, on_pol: bool) -> list[tuple[str, str | None, str, str]]:
    """Profile rows of our algorithm class (algorithm.class_name, module:Class) for its loop kind."""
    module, _, cls = str(cfg.algo.algorithm.class_name).partition(":")
    return [(module, cls, attr, category) for attr, category in ALGORITHM_METHODS[on_pol]]
