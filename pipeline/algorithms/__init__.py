"""Learning algorithms, one module each: PPO (rsl-rl-lib, shaped), DDPG, TD3 and SAC (ours, in rsl_rl's style)."""

from __future__ import annotations

import copy
from typing import Any

from envs.config import is_int, is_real, require, to_dict
from pipeline.shaping import Shaping


def build_train_cfg(algo_cfg: Any, shaping_cfg: Any | None, algo: str | None = None) -> dict:
    """The runner's train cfg: ``conf/algo/<algo>.yaml`` with ``conf/shaping/*.yaml`` as its ``shaping`` key.

    The shaping is the runner's (``pipeline.runners.holdback``); the runner hands it to an algorithm only as a
    critic hook, where the algorithm declares one (``value_shaping = True``).

    Args:
        algo_cfg: The algo group (plain dict or OmegaConf); its ``name`` key is dropped.
        shaping_cfg: The shaping group (``None``: no shaping).
        algo: The algo this cfg must be (e.g. ``"ddpg"``); None: any.

    Returns:
        A fresh nested dict for ``OnPolicyRunner`` / ``OffPolicyRunner(env, train_cfg, ...)``.

    Raises:
        ValueError: If the algo config is not ``algo``'s or the shaping config is invalid.
    """
    cfg = copy.deepcopy(to_dict(algo_cfg))
    cfg.pop("runner", None)  # the stage's choice of runner, not the runner's own config
    name = cfg.pop("name", algo)
    if (algo is not None and name != algo) or "algorithm" not in cfg:
        raise ValueError(f"algo is {name!r}; allowed: {algo or 'an algo'!r} with an 'algorithm' section.")
    check_algorithm(cfg["algorithm"])
    shaping = to_dict(shaping_cfg) if shaping_cfg is not None else {"name": "none"}
    # Fail on a bad shaping now rather than inside the runner
    Shaping(shaping, cfg["algorithm"].get("gamma", 0.99))
    cfg["shaping"] = shaping
    return cfg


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


__all__ = ["build_train_cfg", "check_algorithm", "to_dict"]
