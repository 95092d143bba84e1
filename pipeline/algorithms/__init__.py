"""Learning algorithms: PPO (rsl-rl-lib, shaped) and DDPG (ours, in rsl_rl's style)."""

from __future__ import annotations

import copy
from typing import Any

from envs.config import to_dict
from pipeline.shaping import Shaping


def build_train_cfg(algo_cfg: Any, shaping_cfg: Any | None, algo: str) -> dict:
    """The runner's train cfg: ``conf/algo/<algo>.yaml`` with ``conf/shaping/*.yaml`` as ``algorithm.shaping``.

    Args:
        algo_cfg: The algo group (plain dict or OmegaConf); its ``name`` key is dropped.
        shaping_cfg: The shaping group (``None``: no shaping), passed to the algorithm.
        algo: The algo this cfg must be (``"ppo"`` or ``"ddpg"``).

    Returns:
        A fresh nested dict for ``OnPolicyRunner`` / ``OffPolicyRunner(env, train_cfg, ...)``.

    Raises:
        ValueError: If the algo config is not ``algo``'s or the shaping config is invalid.
    """
    cfg = copy.deepcopy(to_dict(algo_cfg))
    name = cfg.pop("name", algo)
    if name != algo or "algorithm" not in cfg:
        raise ValueError(f"algo is {name!r}; allowed: {algo!r} with an 'algorithm' section.")
    shaping = to_dict(shaping_cfg) if shaping_cfg is not None else {"name": "none"}
    # Fail on a bad shaping now rather than inside the runner
    Shaping(shaping, cfg["algorithm"].get("gamma", 0.99))
    cfg["algorithm"]["shaping"] = shaping
    return cfg


__all__ = ["build_train_cfg", "to_dict"]
