"""Loading and checking env configs: one error type, one sentence per bad value."""

from __future__ import annotations

import math

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

# conf/ sits next to envs/ in the repository; it is the single source of truth for every number.
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


class ConfigError(ValueError):
    """A config value a user can fix: the message names the key, the value and what is allowed."""


def is_int(v: Any) -> bool:
    """An integer, not a bool (YAML's true is an int to Python): the type a count or seed must have."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_real(v: Any) -> bool:
    """A finite number, not a bool: what a rate, length or weight must be (NaN and infinity pass > and < checks)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def require(ok: bool, key: str, value: Any, allowed: str) -> None:
    """Raise ConfigError("<key> = <value> is invalid: <allowed>.") unless ok."""
    if not ok:
        raise ConfigError(f"{key} = {value!r} is invalid: {allowed}.")


def choose(table: Mapping[str, Any], key: str, value: str) -> Any:
    """Look `value` up in `table`, or raise a ConfigError listing the allowed names."""
    require(value in table, key, value, "must be one of " + ", ".join(sorted(table)))
    return table[value]


def to_dict(cfg: DictConfig | Mapping[str, Any]) -> dict[str, Any]:
    """A plain, resolved dict from a DictConfig or a mapping."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return OmegaConf.to_container(OmegaConf.create(dict(cfg)), resolve=True)  # type: ignore[return-value]


def load_group_file(group: str, name: str) -> DictConfig:
    """One YAML file of a config group, with same-group `defaults` (Hydra's "extend a config") applied."""
    path = CONF_DIR / group / f"{name}.yaml"
    choose({p.stem: p for p in (CONF_DIR / group).glob("*.yaml")}, group, name)
    node = OmegaConf.load(path)
    bases = node.pop("defaults", [])
    merged = OmegaConf.create()
    for base in bases:
        merged = OmegaConf.merge(merged, node if base == "_self_" else load_group_file(group, base))
    return merged if "_self_" in bases else OmegaConf.merge(merged, node)


def load_env_cfg(name: str = "turtlebot3_stage2", reward: str = "progress") -> DictConfig:
    """The env config `name` with reward `reward`, as Hydra composes `env=<name> reward=<reward>`.

    For users outside a Hydra app (the gymnasium wrapper, notebooks, tests).
    """
    cfg = load_group_file("env", name)
    cfg.reward = load_group_file("reward", reward)
    return cfg


