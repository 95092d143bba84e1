"""The cells of report.matrix (algo x shaping x seed) and where each one's training and evaluation live.

The variant stage counts finished cells with it and the report reads them through it, so both resolve a
cell's folders by the same config rules train and evaluate use.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from pipeline.params import validate_matrix


@dataclass(frozen=True)
class Cell:
    """One run of the matrix: where its training and its evaluation are."""

    algo: str
    shaping: str
    seed: int
    run_dir: Path
    eval_dir: Path

    @property
    def variant(self) -> str:
        return f"{self.algo}-{self.shaping}"


def with_values(cfg: DictConfig, values: dict[str, Any]) -> DictConfig:
    """A copy of `cfg` (interpolations kept, so run dirs follow) with dotted keys set: {"seed": 3}."""
    c = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    for key, value in values.items():
        OmegaConf.update(c, key, value, merge=False)
    return c


def cells(cfg: DictConfig) -> list[Cell]:
    """The matrix's runs, their dirs resolved by the same config rules train and evaluate use."""
    from pipeline.evaluate import eval_dir

    m = validate_matrix(cfg.report.matrix)
    out = []
    for algo in m["algo"]:
        for shaping in m["shaping"]:
            for seed in m["seed"]:
                # this cell's config: train.run_dir and evaluate.out_dir interpolate algo, shaping and seed
                c = with_values(cfg, {"algo.name": algo, "shaping.name": shaping, "seed": seed})
                run_dir = Path(c.train.run_dir)
                out.append(Cell(algo, shaping, seed, run_dir, eval_dir(c, run_dir)))
    return out
