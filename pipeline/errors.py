"""The typed errors a stage raises; only the CLI layer (pipeline.cli.run_stage) turns them into exit codes."""

from __future__ import annotations

from envs.config import ConfigError


class NaNError(RuntimeError):
    """A loss or a parameter became NaN or infinite (the run is marked FAILED, its last checkpoint kept)."""


EXIT_CODES: dict[type[Exception], int] = {ConfigError: 2, NaNError: 3}
"""Exit status per error type: bad input 2, a diverged training 3."""

__all__ = ["EXIT_CODES", "ConfigError", "NaNError"]
