"""What `resume=true` may change, and whose run a run dir is: the checks a resume passes before anything is written.

The checkpoint records its run's fingerprint: every leaf of the config sections that define a run (RUN_SECTIONS,
resolved, URIs masked). A resume compares this config against it key by key. Only the keys of MAY_CHANGE may differ,
and a budget (BUDGETS) may only grow; the first other difference is refused in one sentence naming the key and both
values. Tracking (tracking.*: the store, the model mode) is outside RUN_SECTIONS: it may change. A resumed run is then
one run with one config, so its config.yaml, its MLflow params and its checkpoint agree (PPO bf16 -> fp32 mixed two).

run.json binds the run dir to its seed and MLflow run (`binding`): a run dir copied or moved elsewhere, or resumed with
another seed, is refused rather than appended to the MLflow run it names (which is another folder's).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from envs.config import ConfigError, is_int, require, to_dict
from envs.schema import check_file
from pipeline.tracking import flatten
from pipeline.uri import redacted_config

RUN_SECTIONS = ("env", "algo", "shaping", "train", "seed", "backend", "device", "experiment_name")
"""What a run is: every leaf under these is compared on resume."""
MAY_CHANGE = {
    "train.progress": "how progress shows",
    "train.overwrite": "false on every resume (true starts anew)",
    "train.run_dir": "where the run is: run.json binds it instead (`check_binding`)",
}
"""The keys of RUN_SECTIONS a resume may change, and why each cannot change what is trained."""
BUDGETS = ("train.episodes", "train.env_steps")
"""The budget may grow (a finished run trained on), never shrink or change kind."""
MISSING = "<missing>"
OUT = "set train.overwrite=true to start anew"


def fingerprint(cfg: DictConfig) -> dict[str, Any]:
    """What defines the run of `cfg`: its RUN_SECTIONS, resolved, every string URI-masked (a checkpoint is a file)."""
    plain = redacted_config(to_dict(cfg))
    return {k: plain[k] for k in RUN_SECTIONS if k in plain}


def check_fingerprint(saved: dict[str, Any], cfg: DictConfig, ckpt: Path) -> None:
    """Raise ConfigError at the first key where `cfg` differs from the checkpoint's fingerprint `saved`, unless
    MAY_CHANGE lists it or it is a budget that grew."""
    was, now = flatten(saved), flatten(fingerprint(cfg))
    for key in sorted(set(was) | set(now)):
        a, b = was.get(key, MISSING), now.get(key, MISSING)
        if key in MAY_CHANGE or a == b or (key in BUDGETS and is_int(a) and is_int(b) and b >= a):
            continue
        grow = " (a budget may only grow)" if key in BUDGETS else ""
        raise ConfigError(f"{key} = {b!r} is invalid: {ckpt} was trained with {key} = {a!r}{grow}, and resume=true "
                          f"continues a run only with the config it was trained with; resume with {key}={a!r}, or "
                          f"{OUT}.")


def binding(out: Path, seed: int, run_id: str | None) -> dict[str, Any]:
    """What run.json records: the MLflow run of the run dir `out` trained with `seed`."""
    return {"run_id": run_id, "run_dir": str(out), "seed": int(seed)}


def read_run(out: Path, key: str, remedy: str) -> dict[str, Any] | None:
    """run.json of the run dir `out`, held against its declaration (envs/files.yaml) before any field is read, or
    None where the run dir has none (a run trained before run.json existed). Raises ConfigError naming `key` = out."""
    path = out / "run.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as err:  # UnicodeDecodeError is a ValueError
        require(False, key, str(out), f"{path} is not JSON ({type(err).__name__}); {remedy}")
    return check_file("run.json", doc, key, out, path, remedy)


def check_binding(marker: dict[str, Any] | None, out: Path, seed: int, ckpt_run_id: str | None) -> None:
    """Raise ConfigError unless run.json (`marker`) binds this run dir and seed (and the checkpoint's MLflow run)."""
    where = out / "run.json"
    if marker is None:
        raise ConfigError(f"resume = True is invalid: {out} holds a checkpoint but no run.json naming its run dir, "
                          f"seed and MLflow run; {OUT}.")
    if "run_dir" not in marker or "seed" not in marker:
        raise ConfigError(f"resume = True is invalid: {where} does not record its run dir and seed (an older lyapnav "
                          f"wrote it), so a copied run could not be told; {OUT}.")
    got = (marker["run_dir"], marker["seed"])
    if got != (str(out), int(seed)):
        raise ConfigError(f"resume = True is invalid: {where} belongs to the run in {marker['run_dir']} with seed "
                          f"{marker['seed']} (MLflow run {marker['run_id']}), not to {out} with seed {seed}: the "
                          f"folder was copied or moved, and resuming would append to that run; {OUT}.")
    if ckpt_run_id is not None and marker["run_id"] != ckpt_run_id:
        raise ConfigError(f"resume = True is invalid: {where} names MLflow run {marker['run_id']} and "
                          f"{out / 'checkpoint.pt'} run {ckpt_run_id}: they come from two runs; {OUT}.")
