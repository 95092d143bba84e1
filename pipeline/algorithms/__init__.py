"""Learning algorithms: PPO (rsl-rl-lib, shaped) and DDPG (ours, in rsl_rl's style)."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf


def to_dict(cfg: Any) -> dict:
    """A config as a plain, resolved dict (OmegaConf containers are converted, dicts copied).

    Raises:
        TypeError: If ``cfg`` is neither a mapping nor an OmegaConf DictConfig.
    """
    if isinstance(cfg, (DictConfig, ListConfig)):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    if not isinstance(cfg, dict):
        raise TypeError(f"config is a {type(cfg).__name__}; allowed: a dict or an OmegaConf DictConfig.")
    return dict(cfg)
