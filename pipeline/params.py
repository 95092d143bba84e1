"""params.yaml, composed from conf/: the values DVC tracks, the matrix it runs and the choices its stages get.

    python -m pipeline.params [experiment=smoke] [reward=robotis]   # compose params.yaml (then `dvc repro`)
    python -m pipeline.params --check                               # the `params` stage of dvc.yaml

`dvc exp run [-S experiment=smoke]` composes params.yaml itself (.dvc/config: hydra.enabled) with the same
function, dvc.utils.hydra.compose_and_dump, so both write the same bytes. conf/ is the single source of
truth: params.yaml must be the composition of conf/ for the config-group choices it names (CHOICES), the
ones dvc.yaml hands every stage. A value override (`-S train.episodes=5`) would reach DVC but not the
stages, which compose conf/ themselves, so the check refuses it: put the change in conf/ (a preset).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from envs.config import CONF_DIR, ConfigError, choose, is_int, require
from pipeline.cli import run_stage
from pipeline.uri import reveal

ROOT = CONF_DIR.parent
PARAMS = ROOT / "params.yaml"
CONFIG_NAME = "config"

# config group -> the key of the composed config that names its choice (dvc.yaml passes these to stages)
CHOICES = {
    "experiment": "experiment_name",
    "env": "env.name",
    "reward": "env.reward.name",
    "algo": "algo.name",
    "shaping": "shaping.name",
}
# matrix key -> the config group its values name (seed names none)
MATRIX_GROUPS = {"algo": "algo", "shaping": "shaping"}


def options(group: str) -> dict[str, Path]:
    """The configs of a group: name -> conf/<group>/<name>.yaml."""
    return {p.stem: p for p in sorted((CONF_DIR / group).glob("*.yaml"))}


def write(path: Path = PARAMS, overrides: list[str] | None = None) -> None:
    """Compose conf/ with `overrides` into `path`, exactly as `dvc exp run` does."""
    from dvc.utils.hydra import compose_and_dump

    compose_and_dump(path, str(CONF_DIR), None, CONFIG_NAME, str(ROOT), list(overrides or []))


def config(overrides: list[str]) -> DictConfig:
    """conf/ composed with `overrides`, as a stage's command line composes it (benchmarks and scripts build runs
    from this one composition)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException

    try:
        with initialize_config_dir(str(CONF_DIR), version_base=None):
            return hydra_compose(config_name=CONFIG_NAME, overrides=list(overrides))
    except HydraException as err:
        first = str(err).strip().splitlines()[0]
        raise ConfigError(
            f"overrides = {overrides!r} are invalid: conf/ cannot be composed with them ({first})."
        ) from None


def compose(overrides: list[str]) -> dict[str, Any]:
    """conf/ composed with `overrides` and resolved, as a plain dict (what params.yaml must hold)."""
    return OmegaConf.to_container(config(overrides), resolve=True)  # type: ignore[return-value]


def recompose(extra: list[str]) -> DictConfig:
    """conf/ composed as this process's own command line composed it, with `extra` overrides on top (they replace
    the command line's own value of the same key): one stage composing another's config, as its CLI would.
    Inside a Hydra app it composes through that app (its search path, its overrides); outside, from CONF_DIR."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    def key(o: str) -> str:
        return o.split("=", 1)[0].lstrip("+~")

    base = list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []
    replaced = {key(e) for e in extra}
    overrides = [o for o in base if key(o) not in replaced] + list(extra)
    if GlobalHydra.instance().is_initialized():
        cfg = hydra_compose(config_name=CONFIG_NAME, overrides=overrides)
    else:
        with initialize_config_dir(str(CONF_DIR), version_base=None):
            cfg = hydra_compose(config_name=CONFIG_NAME, overrides=overrides)
    reveal(cfg)  # the command line's URIs reached Hydra as their stand-ins (pipeline.cli.hide_uris)
    return cfg


def choices(params: dict[str, Any]) -> list[str]:
    """The group overrides params.yaml was composed with, read back from the names it holds."""
    cfg = OmegaConf.create(params)
    out = []
    for group, key in CHOICES.items():
        name = OmegaConf.select(cfg, key)
        allowed = ", ".join(options(group))
        require(
            name in options(group),
            f"params.yaml key {key}",
            name,
            f"it must name a config conf/{group}/<name>.yaml, one of {allowed}",
        )
        out.append(f"{group}={name}")
    return out


def validate_matrix(matrix: DictConfig | dict[str, Any], key: str = "report.matrix") -> dict[str, list]:
    """Check the pipeline's variants: each algo and shaping names a config, seeds are distinct ints >= 0."""
    m = OmegaConf.to_container(matrix, resolve=True) if isinstance(matrix, DictConfig) else dict(matrix)
    require(
        set(m) == {"algo", "shaping", "seed"},
        key,
        sorted(m),
        "it must have exactly the keys algo, shaping, seed",
    )
    for name, values in m.items():
        require(
            isinstance(values, list) and len(values) > 0 and len(set(map(str, values))) == len(values),
            f"{key}.{name}",
            values,
            "it must be a non-empty list without repeats",
        )
    for name, group in MATRIX_GROUPS.items():
        for value in m[name]:
            choose(options(group), f"{key}.{name}", value)
    for seed in m["seed"]:
        require(
            is_int(seed) and seed >= 0,
            f"{key}.seed",
            seed,
            "every seed must be an integer >= 0",
        )
    return m


def first_difference(got: Any, want: Any, key: str = "") -> tuple[str, Any, Any] | None:
    # depth-first: the first dotted key whose value differs (a missing key reads as <missing>)
    if isinstance(got, dict) and isinstance(want, dict):
        for k in sorted(set(got) | set(want), key=str):
            sub = f"{key}.{k}" if key else str(k)
            found = first_difference(got.get(k, "<missing>"), want.get(k, "<missing>"), sub)
            if found:
                return found
        return None
    return None if got == want else (key, got, want)


def check(path: Path = PARAMS) -> dict[str, Any]:
    """Raise ConfigError unless `path` is conf/ composed for the choices it names, with a valid matrix."""
    require(
        path.exists(),
        "params.yaml",
        str(path),
        "it does not exist: compose it with python -m pipeline.params",
    )
    params = yaml.safe_load(path.read_text())
    overrides = choices(params)
    diff = first_difference(params, compose(overrides))
    if diff:
        key, got, want = diff
        raise ConfigError(
            f"params.yaml key {key} = {got!r} is invalid: conf/ composed with {' '.join(overrides)} gives "
            f"{want!r}; conf/ is the single source of truth, so change conf/ (or add a preset and pass "
            "-S experiment=<name>) "
            "and recompose with dvc exp run or python -m pipeline.params."
        )
    matrix = validate_matrix(params["report"]["matrix"])
    return {"params": str(path), "choices": overrides, "matrix": matrix}


def run(cfg: DictConfig) -> dict[str, Any]:
    """--check: verify params.yaml (and write cfg.token for DVC); otherwise compose it with cfg.overrides."""
    path = Path(cfg.path)
    if cfg.check:
        result = check(path)
        if cfg.token:
            # a fixed text: stages depend on it for order only, so a passing check never reruns them
            Path(cfg.token).parent.mkdir(parents=True, exist_ok=True)
            Path(cfg.token).write_text("params.yaml is the composition of conf/ for the choices it names\n")
        return result
    for override in cfg.overrides:
        group, _, value = override.partition("=")
        # only group choices: a value override would write a params.yaml that --check then refuses
        require(group in CHOICES and "." not in group, "overrides", override,
                f"params.yaml is composed from conf/ and may only choose config groups ({', '.join(CHOICES)}); "
                "put values in conf/ (e.g. a new conf/experiment/<name>.yaml) and choose it with experiment=<name>")
        choose(options(group), group, value)
    # compose and check in memory first: a bad override or matrix leaves params.yaml as it was
    validate_matrix(compose(list(cfg.overrides))["report"]["matrix"])
    write(path, list(cfg.overrides))
    return {"params": str(path), "overrides": list(cfg.overrides)}


def main(argv: list[str]) -> None:
    """python -m pipeline.params [--check [--token FILE]] [override ...]"""
    check_flag = "--check" in argv
    token = argv[argv.index("--token") + 1] if "--token" in argv else None
    overrides = [
        a for i, a in enumerate(argv) if not a.startswith("--") and (i == 0 or argv[i - 1] != "--token")
    ]
    run_stage(
        run,
        OmegaConf.create({"check": check_flag, "token": token, "path": str(PARAMS), "overrides": overrides}),
    )


if __name__ == "__main__":
    main(sys.argv[1:])
