"""python -m pipeline.report [experiment=...]: the report stage's CLI."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from envs.config import CONF_DIR
from pipeline.cli import hydra_main, run_stage
from pipeline.report import run


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage(run, cfg)


if __name__ == "__main__":
    hydra_main(main)
