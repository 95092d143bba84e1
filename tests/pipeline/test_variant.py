"""pipeline.variant: a variant's seeds in a process pool give the same cells as one seed at a time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_train import read_returns, runs, smoke_cfg

from envs.config import ConfigError
from pipeline import train, variant


def test_pool_cells_equal_single_runs_and_print_one_line_each(tmp_path, capsys):
    for sub in ("pool", "alone"):
        (tmp_path / sub).mkdir()
    cfg = smoke_cfg(tmp_path / "pool", "algo=ppo", "shaping=none", "report.matrix.seed=[0,1,2]", "variant.jobs=2")
    result = variant.run(cfg)
    assert [Path(c["run_dir"]).name for c in result["cells"]] == ["s0", "s1", "s2"]
    # one MLflow run per cell, named as a single run would be
    _, found = runs(tmp_path / "pool")
    assert sorted(r.info.run_name for r in found) == ["ppo-none-s0", "ppo-none-s1", "ppo-none-s2"]
    assert all(r.info.status == "FINISHED" for r in found)
    # a worker that ran another cell first gives the numbers of a fresh in-process run
    alone = train.run(smoke_cfg(tmp_path / "alone", "algo=ppo", "shaping=none", "seed=2"))
    assert read_returns(Path(result["cells"][2]["run_dir"])) == read_returns(Path(alone["run_dir"]))
    # progress: a header, then exactly one line per cell, naming it, the count, an ETA and the matrix total
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("[train ppo-none")]
    assert lines[0] == "[train ppo-none] 3 seeds on 2 worker(s)"
    cells = lines[1:]
    assert len(cells) == 3 and all("variant ETA" in x and "cells trained" in x for x in cells)
    assert {x.split("] ")[1].split()[0] for x in cells} == {"s0", "s1", "s2"}
    assert cells[-1].startswith("[train ppo-none 3/3]") and "matrix: 3/" in cells[-1]


def test_evaluate_stage_runs_every_seed(tmp_path):
    cfg = smoke_cfg(tmp_path, "algo=ppo", "shaping=none", "report.matrix.seed=[0,1]", "evaluate.episodes=4",
                    "evaluate.trajectories=2")
    variant.run(cfg)
    cfg.variant.stage = "evaluate"
    result = variant.run(cfg)
    for cell, seed in zip(result["cells"], (0, 1)):
        doc = json.loads((Path(cell["out_dir"]) / "eval.json").read_text())
        assert doc["seed"] == seed and set(doc["starts"]) == {"origin", "random"}
        assert Path(cell["out_dir"]).parts[-2:] == ("ppo-none", f"s{seed}")


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("variant.stage=report", "variant.stage"),
        ("variant.jobs=0", "variant.jobs"),
        ("variant.jobs=two", "variant.jobs"),
        ("variant.launcher=slurm", "variant.launcher"),
        ("report.matrix.seed=[]", "report.matrix.seed"),
        ("report.matrix.seed=[0,-1]", "report.matrix.seed"),
        ("train.episodes=0", "train.episodes"),  # a cell's own check runs before any worker starts
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, override, key):
    cfg = smoke_cfg(tmp_path, override)
    with pytest.raises(ConfigError) as err:
        variant.run(cfg)
    assert str(err.value).startswith(f"{key} = ")
    assert not (tmp_path / "artifacts").exists() and not (tmp_path / "mlflow.db").exists()


def test_every_cells_dir_is_checked_before_any_cell_starts(tmp_path):
    # issue 22, item 6: seed 2 comes first, a folder no train run created sits at s1; before, seed 2 trained and
    # only then was s1 refused. Now the whole matrix is refused first, and s2 stays absent
    cfg = smoke_cfg(tmp_path, "algo=ppo", "shaping=none", "report.matrix.seed=[2,1]")
    foreign = tmp_path / "artifacts/runs/smoke/ppo-none/s1"
    foreign.mkdir(parents=True)
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError) as err:
        variant.run(cfg)
    assert str(err.value).startswith(f"train.run_dir = '{foreign}' is invalid: it is a non-empty folder that no "
                                     "train run created")
    assert not (foreign.parent / "s2").exists() and not (tmp_path / "mlflow.db").exists()
    assert (foreign / "notes.txt").read_text() == "mine"


def test_the_ray_launcher_without_ray_installed_says_how_to_get_it(tmp_path, monkeypatch):
    real = variant.importlib.util.find_spec
    monkeypatch.setattr(variant.importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ConfigError) as err:
        variant.run(smoke_cfg(tmp_path, "variant.launcher=ray"))
    assert str(err.value) == ("variant.launcher = 'ray' is invalid: it needs Ray, which is not installed: "
                              'pip install -e ".[cluster]".')
    assert not (tmp_path / "artifacts").exists() and not (tmp_path / "mlflow.db").exists()
