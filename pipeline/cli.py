"""What every stage's __main__ shares: run the stage, turn a ConfigError into one sentence and exit 2."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig

from envs.config import ConfigError


def run_stage(run: Callable[[DictConfig], dict[str, Any]], cfg: DictConfig) -> dict[str, Any]:
    """Call `run(cfg)`; print its result as JSON, or the config error as one line on stderr and exit 2."""
    try:
        result = run(cfg)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(result))
    return result
