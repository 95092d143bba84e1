"""The report stage on hand-made runs: Table 2 and intervals by hand, wording, determinism, bad input."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from envs.config import CONF_DIR, ConfigError
from pipeline import report
from tests.conftest import stage_cli

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 4
SEEDS = [0, 1, 2]
# eval success rate per (algo, shaping) and seed: PPO clearly better with shaping, DDPG the same
SUCCESS = {
    ("ppo", "none"): [0.5, 0.6, 0.7],
    ("ppo", "lyapunov"): [1.0, 1.0, 1.0],
    ("ddpg", "none"): [0.5, 0.6, 0.7],
    ("ddpg", "lyapunov"): [0.6, 0.5, 0.7],
}


def make_cfg(tmp_path: Path, *overrides: str):
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return compose(
            "config",
            [
                f"artifacts_dir={tmp_path / 'artifacts'}",
                f"report.out_dir={tmp_path / 'reports'}",
                f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
                "report.window=2",
                "report.bootstrap.resamples=2000",
                *overrides,
            ],
        )


def fake_runs(cfg) -> None:
    """episodes.csv with return_e = e + seed (+ 10 for PPO), eval.json and a trajectories.png per cell."""
    png = ROOT / "reports/figures/world.png"
    for c in report.cells(cfg):
        c.run_dir.mkdir(parents=True)
        offset = 10.0 if c.algo == "ppo" else 0.0
        with open(c.run_dir / "episodes.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["episode", "env_steps", "return", "length", "goals", "collision", "wall_time"])
            w.writerows([e, 10 * (e + 1), e + c.seed + offset, 10, 0, 0, 0.1 * e] for e in range(EPISODES))
        success = SUCCESS[(c.algo, c.shaping)][c.seed]
        c.eval_dir.mkdir(parents=True)
        (c.eval_dir / "eval.json").write_text(
            json.dumps(
                {
                    "eval/success_rate": success,
                    "eval/collision_rate": 1 - success,
                    "eval/timeout_rate": 0.0,
                    "eval/spl": 0.8 * success,
                    "eval/episodes": 200.0,
                }
            )
        )
        shutil.copyfile(png, c.eval_dir / "trajectories.png")


@pytest.fixture
def runs(tmp_path):
    cfg = make_cfg(tmp_path)
    fake_runs(cfg)
    return cfg


def test_smooth_and_band_hand_computed():
    assert report.smooth(np.array([1.0, 2.0, 3.0, 4.0]), 2).tolist() == [1.0, 1.5, 2.5, 3.5]
    assert report.smooth(np.array([3.0, 0.0, 3.0]), 5).tolist() == [3.0, 1.5, 2.0]
    mean, half = report.seed_band(np.array([[0.0, 2.0], [2.0, 4.0]]), 0.95)
    # two seeds: t_{0.975, 1} = 12.706, s = sqrt(2), half = 12.706 * sqrt(2) / sqrt(2)
    assert mean.tolist() == [1.0, 3.0] and np.allclose(half, 12.7062047, atol=1e-6)
    assert report.seed_band(np.array([[1.0, 2.0]]), 0.95)[1] is None


def test_bootstrap_intervals_and_verdicts():
    rng = np.random.default_rng(0)
    assert report.bootstrap_ci(np.array([0.4]), 0.95, 1000, rng) is None
    lo, hi = report.bootstrap_ci(np.array([0.1, 0.2, 0.3]), 0.95, 5000, rng)
    assert 0.1 <= lo < 0.2 < hi <= 0.3
    diff = report.bootstrap_diff_ci(np.array([1.0, 1.0]), np.array([0.5, 0.7]), 0.95, 5000, rng)
    assert 0.3 <= diff[0] <= diff[1] <= 0.5
    assert [report.verdict_sign(ci) for ci in ((0.1, 0.3), (-0.3, -0.1), (-0.1, 0.2), (0.0, 0.2), None)] == [
        1,
        -1,
        0,
        0,
        0,
    ]


def test_table2_curves_and_evaluation_from_the_runs(runs):
    out = Path(runs.report.out_dir)
    result = report.run(runs)
    assert result["variants"] == ["ddpg-lyapunov", "ddpg-none", "ppo-lyapunov", "ppo-none"]
    # return_e = e + seed, window 2: per seed [s, s+.5, s+1.5, s+2.5]; seed mean -> [1, 1.5, 2.5, 3.5]
    with open(out / "results/table2.csv") as fh:
        t2 = {row["variant"]: row for row in csv.DictReader(fh)}
    assert [float(t2["ddpg-none"][k]) for k in ("min", "max", "avg")] == [1.0, 3.5, 2.125]
    assert [float(t2["ppo-none"][k]) for k in ("min", "max", "avg", "paper_avg")] == [
        11.0,
        13.5,
        12.125,
        -679.43,
    ]
    with open(out / "results/curves/ddpg-none.csv") as fh:
        assert [float(r["return_smoothed_mean"]) for r in csv.DictReader(fh)] == [1.0, 1.5, 2.5, 3.5]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ppo-lyapunov"]["success_rate"] == 1.0 and metrics["ppo-none"]["seeds"] == 3
    assert (
        metrics["ppo-none"]["success_rate_ci_low"] >= 0.5
        and metrics["ppo-none"]["success_rate_ci_high"] <= 0.7
    )
    md = (out / "report.md").read_text()
    # PPO: every lyapunov seed beats every none seed, so the interval excludes 0; DDPG's includes it
    assert "PPO, lyapunov vs none: success rate +40.0 pp" in md and "higher with shaping" in md
    assert "DDPG, lyapunov vs none: success rate +0.0 pp" in md and "no difference shown" in md
    for name in (
        "reward_ddpg_wo_rs",
        "reward_ppo_wo_rs",
        "reward_ddpg_with_rs",
        "reward_ppo_with_rs",
        "reward_all",
    ):
        assert f"(results/{name}.png)" in md and (out / f"results/{name}.png").stat().st_size > 0
    # the report is an MLflow run of the experiment, its files its artifacts
    client = MlflowClient(tracking_uri=runs.tracking.uri)
    run = client.get_run(result["mlflow_run_id"])
    assert run.data.tags["stage"] == "report" and run.info.status == "FINISHED"
    assert {"report.md", "metrics.json", "results"} <= {
        a.path for a in client.list_artifacts(run.info.run_id)
    }
    # the same inputs give the same bytes, figures included
    first = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    shutil.rmtree(out)
    report.run(runs)
    assert first == {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def test_a_missing_evaluation_names_the_matrix_and_writes_nothing(runs, tmp_path):
    (report.cells(runs)[-1].eval_dir / "eval.json").unlink()
    with pytest.raises(
        ConfigError, match=r"report.matrix = .* is invalid: 1 of its runs are not trained or "
    ):
        report.run(runs)
    assert not (tmp_path / "reports").exists()


def test_a_matrix_value_naming_no_config_is_one_sentence(runs):
    runs.report.matrix.shaping = ["none", "lyapunov", "lyapunovv"]
    with pytest.raises(ConfigError) as err:
        report.run(runs)
    assert str(err.value) == (
        "report.matrix.shaping = 'lyapunovv' is invalid: must be one of lyapunov, "
        "lyapunov_value, none, potential."
    )


def test_no_runs_is_one_sentence_exit_2_and_no_report(tmp_path):
    proc = stage_cli("pipeline.report", tmp_path, "experiment=smoke", f"artifacts_dir={tmp_path / 'a'}",
                     f"report.out_dir={tmp_path / 'reports'}", f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
                     timeout=120)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, proc.stderr[-1000:]
    assert errors[0].startswith(
        "error: experiment_name = 'smoke' is invalid: it has no finished train run of report.matrix"
    )
    assert not (tmp_path / "reports").exists() and not (tmp_path / "mlflow.db").exists()
