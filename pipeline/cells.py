"""The cells of report.matrix (algo x shaping x seed) and where each one's training and evaluation live.

The variant stage counts finished cells with it and the report reads them through it, so both resolve a
cell's folders by the rules train and evaluate use (pipeline.paths).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from envs.config import require, to_dict

from pipeline.params import validate_matrix
from pipeline.paths import eval_dir, run_dir


@dataclass(frozen=True)
class Cell:
    """One run of the matrix: where its training and its evaluation are."""

    algo: str
    shaping: str
    seed: int
    run_dir: Path
    eval_dir: Path
    experiment: str = ""
    """The experiment whose run dirs hold it (a pooled report reads several)."""

    @property
    def variant(self) -> str:
        return f"{self.algo}-{self.shaping}"


def with_values(cfg: DictConfig, values: dict[str, Any]) -> DictConfig:
    """A copy of `cfg` (interpolations kept, so run dirs follow) with dotted keys set: {"seed": 3}."""
    c = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    for key, value in values.items():
        OmegaConf.update(c, key, value, merge=False)
    return c


def _seed_list(cfg: DictConfig, seeds: Any, key: str) -> list[int]:
    """`seeds` checked as report.matrix.seed is (distinct integers >= 0), errors naming `key`."""
    matrix = {"algo": list(cfg.report.matrix.algo), "shaping": list(cfg.report.matrix.shaping), "seed": seeds}
    return list(validate_matrix(matrix, key)["seed"])


def sources(cfg: DictConfig) -> list[tuple[str, list[int]]]:
    """(experiment, seeds) whose runs the matrix holds: report.sources where set (a pooled report over several
    experiments' run dirs), else this experiment's own report.matrix.seed. Pooled seeds must be distinct: the same
    seed of the same config is the same run, counted twice."""
    pooled = OmegaConf.select(cfg, "report.sources")
    if not pooled:
        return [(str(cfg.experiment_name), list(validate_matrix(cfg.report.matrix)["seed"]))]
    listed = OmegaConf.to_container(pooled, resolve=True) if isinstance(pooled, ListConfig) else pooled
    require(isinstance(listed, list) and all(isinstance(s, dict) and set(s) == {"experiment", "seed"}
                                             and isinstance(s["experiment"], str) for s in listed),
            "report.sources", listed, "must list {experiment: <name>, seed: [<int>, ...]} entries")
    out, seen = [], {}
    for s in listed:
        seeds = _seed_list(cfg, s["seed"], "report.sources")
        both = sorted(set(seeds) & set(seen))
        if both:
            require(False, "report.sources", listed, f"seed {both[0]} is in both {seen[both[0]]} and "
                    f"{s['experiment']}: pooled seeds must not overlap (one seed of one config is one run)")
        seen.update(dict.fromkeys(seeds, s["experiment"]))
        out.append((s["experiment"], list(seeds)))
    return out


def variant_seeds(cfg: DictConfig, variant: str, seeds: list[int]) -> list[int]:
    """report.variant_seeds[variant] where set (experiment=adaptive: a decided comparison stops adding seeds, so
    its variants have fewer than the undecided ones), else `seeds`."""
    table = OmegaConf.select(cfg, "report.variant_seeds") or {}
    if table:
        names = [f"{a}-{s}" for a in cfg.report.matrix.algo for s in cfg.report.matrix.shaping]
        require(not OmegaConf.select(cfg, "report.sources"), "report.variant_seeds", to_dict(table),
                "must be empty in a pooled report (report.sources gives each source's seeds)")
        unknown = sorted(set(table) - set(names))
        require(not unknown, "report.variant_seeds", to_dict(table), f"{unknown[0] if unknown else ''} is no "
                "variant of report.matrix (" + ", ".join(names) + ")")
    own = table.get(variant) if table else None
    if own is None:
        return seeds
    return _seed_list(cfg, list(own), f"report.variant_seeds.{variant}")


def cells(cfg: DictConfig) -> list[Cell]:
    """The matrix's runs, their dirs resolved by the same config rules train and evaluate use."""
    m = validate_matrix(cfg.report.matrix)
    out = []
    for algo in m["algo"]:
        for shaping in m["shaping"]:
            for experiment, seeds in sources(cfg):
                for seed in variant_seeds(cfg, f"{algo}-{shaping}", seeds):
                    # this cell's config: train.run_dir and evaluate.out_dir interpolate algo, shaping, seed and
                    # the experiment (a source's, in a pooled report)
                    c = with_values(cfg, {"algo.name": algo, "shaping.name": shaping, "seed": seed,
                                          "experiment_name": experiment})
                    run = run_dir(c)
                    out.append(Cell(algo, shaping, seed, run, eval_dir(c, run), experiment))
    return out
