"""What a runner is built from: the train cfg (conf/algo/<name>.yaml + conf/shaping/<name>.yaml) and, bound from it
once per run, the algorithm class and the one `Shaping` both the runner's hold-back and the algorithm's critic hook use.

The train stage's validation calls the runner's ``train_cfg`` (``build_train_cfg``, the runner's own checks, then
`bind`) and builds the run's runner from the `TrainSpec` it returns, so the shaping is made, and checked, once.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from rsl_rl.utils import resolve_callable

from envs.config import require, to_dict
from pipeline.algorithms import check_algorithm
from pipeline.shaping import Shaping, reward_level


@dataclass(frozen=True)
class TrainSpec:
    """A train cfg bound for one run (`bind`)."""

    alg_class: type
    """The class ``algorithm.class_name`` names."""
    shaping: Shaping
    """The run's shaping, bound to the algorithm's gamma: the runner's hold-back shapes with it, and the algorithm
    gets this same object as its ``shaping`` argument where it declares a critic hook."""
    cfg: dict[str, Any]
    """The runner's train cfg, its ``algorithm`` section given ``shaping`` where the class declares the hook."""


def build_train_cfg(algo_cfg: Any, algo: str | None = None) -> dict:
    """The runner's train cfg: ``conf/algo/<algo>.yaml`` as rsl_rl's nested dict.

    Args:
        algo_cfg: The algo group (plain dict or OmegaConf); its ``name`` and ``runner`` keys are dropped.
        algo: The algo this cfg must be (e.g. ``"ddpg"``); None: any.

    Returns:
        A fresh nested dict; `bind` makes the runner's `TrainSpec` of it.

    Raises:
        ValueError: If the algo config is not ``algo``'s, ConfigError for a number out of range.
    """
    cfg = copy.deepcopy(to_dict(algo_cfg))
    cfg.pop("runner", None)  # the stage's choice of runner, not the runner's own config
    name = cfg.pop("name", algo)
    if (algo is not None and name != algo) or "algorithm" not in cfg:
        raise ValueError(f"algo is {name!r}; allowed: {algo or 'an algo'!r} with an 'algorithm' section.")
    check_algorithm(cfg["algorithm"])
    return cfg


def bind(train_cfg: dict, shaping_cfg: Any | None) -> TrainSpec:
    """The `TrainSpec` of a train cfg and a shaping config (conf/shaping/<name>.yaml; None: ``none``): the class
    ``algorithm.class_name`` names, the Shaping made once and bound to the algorithm's gamma (refused by
    `check_support` if it needs a critic hook the class lacks), and the train cfg, its algorithm section given the
    Shaping as the hook's argument where the class declares one.

    Raises:
        ValueError: A bad shaping config (``pipeline.shaping.Shaping``); ConfigError: an unsupported one.
    """
    alg_class = resolve_callable(train_cfg["algorithm"]["class_name"])
    shaping = Shaping(shaping_cfg, train_cfg["algorithm"].get("gamma", 0.99))
    check_support(alg_class, shaping)
    algorithm = dict(train_cfg["algorithm"])
    if getattr(alg_class, "value_shaping", False):
        algorithm["shaping"] = shaping
    return TrainSpec(alg_class, shaping, {**train_cfg, "algorithm": algorithm})


def check_support(alg_class: type, shaping: Shaping) -> None:
    """Refuse a value-level shaping for an algorithm that does not declare a critic hook (``value_shaping``).

    Raises:
        ConfigError: One sentence naming the shaping, the algorithm and what it allows.
    """
    rewards_only = ", ".join(reward_level())
    require(not shaping.shapes_values or getattr(alg_class, "value_shaping", False), "shaping.name", shaping.name,
            f"it shapes the critic's estimates, and {alg_class.__module__}:{alg_class.__name__} declares no "
            f"critic hook (value_shaping = True); allowed with it: {rewards_only}")
