"""Learning algorithms, one module each: PPO (rsl-rl-lib, shaped), DDPG, TD3 and SAC (ours, in rsl_rl's
style).

A runner builds its train cfg (``pipeline.runners.train_cfg``); `check_algorithm` is what every algorithm here
asks of its section's numbers.
"""

from __future__ import annotations

from envs.config import is_int, is_real, require


# numbers every algorithm of ours reads, where it has them: (allowed, what the error says)
_RANGES = {
    "gamma": (lambda v: is_real(v) and 0.0 <= v <= 1.0, "must be a number in [0, 1]"),
    "lam": (lambda v: is_real(v) and 0.0 <= v <= 1.0, "must be a number in [0, 1]"),
    "tau": (lambda v: is_real(v) and 0.0 < v <= 1.0, "must be a number in (0, 1]"),
    "learning_rate": (lambda v: is_real(v) and v > 0.0, "must be a number > 0"),
    "clip_param": (lambda v: is_real(v) and v > 0.0, "must be a number > 0"),
    "num_mini_batches": (lambda v: is_int(v) and v >= 1, "must be an integer >= 1"),
    "num_learning_epochs": (lambda v: is_int(v) and v >= 1, "must be an integer >= 1"),
    "batch_size": (lambda v: is_int(v) and v >= 1, "must be an integer >= 1"),
    "buffer_size": (lambda v: is_int(v) and v >= 1, "must be an integer >= 1"),
}


def check_algorithm(algorithm: dict) -> None:
    """The algorithm section's common numbers in range (NaN, a discount above 1 or 0 mini-batches are refused here,
    before anything runs, in one sentence naming the key)."""
    for key, (ok, allowed) in _RANGES.items():
        if key in algorithm:
            require(ok(algorithm[key]), f"algo.algorithm.{key}", algorithm[key], allowed)
    noise = algorithm.get("noise")
    if isinstance(noise, dict):
        from pipeline.algorithms.ddpg import NOISES

        require(noise.get("type") in NOISES, "algo.algorithm.noise.type", noise.get("type"),
                "must be one of " + ", ".join(NOISES))


__all__ = ["check_algorithm"]
