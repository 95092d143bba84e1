"""The report stage on hand-made runs: Table 2 by hand, rliable verdicts, determinism, bad input."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from envs.config import CONF_DIR, ConfigError
from pipeline import outcomes, report
from pipeline.cells import with_values
from pipeline.report import stats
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
    # experiment=four_algos adds these: TD3 shaped worse on every seed, SAC the same
    ("td3", "none"): [0.8, 0.9, 1.0],
    ("td3", "lyapunov"): [0.2, 0.3, 0.4],
    ("sac", "none"): [0.5, 0.6, 0.7],
    ("sac", "lyapunov"): [0.7, 0.6, 0.5],
}


def make_cfg(tmp_path: Path, *overrides: str, seeds: list[int] = SEEDS):
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return compose(
            "config",
            [
                f"artifacts_dir={tmp_path / 'artifacts'}",
                f"reports_dir={tmp_path / 'reports'}",
                f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
                "report.window=2",
                f"report.matrix.seed=[{','.join(map(str, seeds))}]",
                "report.rliable.reps=200",
                "report.verdict.power.sims=50",
                *overrides,
            ],
        )


def start_entry(successes: int, episode_seed: int, episodes: int = 200) -> dict:
    """One start mode of pipeline/evaluate.py's eval.json: `successes` of `episodes`, the others collisions."""
    counts = {"successes": successes, "collisions": episodes - successes, "timeouts": 0, "episodes": episodes}
    return {"episode_seed": episode_seed, "random_start": episode_seed >= 200000, "world": "turtlebot3_stage2",
            "pybullet_collision": "mesh", **counts, **outcomes.rates(counts), "spl": 0.8 * successes / episodes,
            "time_to_goal_s": 9.0, "return_mean": 100.0, "return_min": -150.0, "return_max": 300.0}


def eval_json(c, success: float, world: str = "turtlebot3_stage2") -> dict:
    """pipeline/evaluate.py's eval.json: from the origin `success` (of 200 episodes), from random starts 0.1 lower."""
    def start(rate: float, episode_seed: int) -> dict:
        return start_entry(round(200 * rate), episode_seed)
    return {"run_dir": str(c.run_dir), "algo": c.algo, "shaping": c.shaping, "seed": c.seed,
            "backend": "pybullet", "engine": "env", "world": world,
            "starts": {"origin": start(success, 100000 + c.seed),
                                              "random": start(success - 0.1, 200000 + c.seed)}}


def fake_runs(cfg, success_shift: float = 0.0) -> None:
    """episodes.csv with return_e = e + seed (+ 10 for PPO), eval.json (SUCCESS + success_shift), a
    trajectories_<start>.png per start."""
    png = ROOT / "reports/figures/world.png"
    for c in report.cells(cfg):
        c.run_dir.mkdir(parents=True)
        offset = 10.0 if c.algo == "ppo" else 0.0
        with open(c.run_dir / "episodes.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["episode", "env_steps", "return", "length", "goals", "collision", "wall_time"])
            w.writerows([e, 10 * (e + 1), e + c.seed + offset, 10, 0, 0, 0.1 * e] for e in range(EPISODES))
        success = SUCCESS[(c.algo, c.shaping)][c.seed % len(SEEDS)] + success_shift
        # what train writes: the whole config of the cell (a pooled report compares them)
        cell = with_values(cfg, {"algo.name": c.algo, "shaping.name": c.shaping, "seed": c.seed,
                                 "train.episodes": EPISODES, "train.env_steps": None})
        (c.run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cell, resolve=True))
        c.eval_dir.mkdir(parents=True)
        (c.eval_dir / "eval.json").write_text(json.dumps(eval_json(c, success, str(cfg.env.name))))
        for start in ("origin", "random"):
            shutil.copyfile(png, c.eval_dir / f"trajectories_{start}.png")


@pytest.fixture
def runs(tmp_path):
    cfg = make_cfg(tmp_path)
    fake_runs(cfg)
    return cfg


def test_smooth_and_band_hand_computed():
    assert stats.smooth(np.array([1.0, 2.0, 3.0, 4.0]), 2).tolist() == [1.0, 1.5, 2.5, 3.5]
    assert stats.smooth(np.array([3.0, 0.0, 3.0]), 5).tolist() == [3.0, 1.5, 2.0]
    mean, half = stats.seed_band(np.array([[0.0, 2.0], [2.0, 4.0]]), 0.95)
    # two seeds: t_{0.975, 1} = 12.706, s = sqrt(2), half = 12.706 * sqrt(2) / sqrt(2)
    assert mean.tolist() == [1.0, 3.0] and np.allclose(half, 12.7062047, atol=1e-6)
    assert stats.seed_band(np.array([[1.0, 2.0]]), 0.95)[1] is None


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
    success = metrics["ppo"]["origin"]["success_rate"]
    assert success["variants"]["lyapunov"]["iqm"] == 1.0 and success["variants"]["none"]["seeds"] == 3
    none = success["variants"]["none"]
    assert 0.5 <= none["mean_ci_low"] <= none["mean"] <= none["mean_ci_high"] <= 0.7
    # PPO: every lyapunov seed beats every none seed (lower collision is better, so there too). 3 vs 3 seeds separate
    # fully by chance 2 times in 20 (either side), the exact two-sided p-value: too few seeds to decide at 5%, and
    # the verdict says how many would (tests/pipeline/test_report_hypotheses.py has the tests by hand)
    for measure in ("success_rate", "collision_rate", "spl"):
        for start in ("origin", "random"):
            imp = metrics["ppo"][start][measure]["improvement"]["lyapunov"]
            assert (imp["p"], imp["p_ci_low"], imp["p_difference"]) == (1.0, 1.0, 0.1)
            assert (imp["verdict"], imp["seeds_shaped"], imp["seeds_unshaped"]) == ("inconclusive", 3, 3)
            assert isinstance(imp["seeds_needed"], int) and imp["seeds_needed"] > 3
            # the primary question (success from random starts) is in a family of 2 (PPO, DDPG), the rest of 12
            assert imp["family"] == ("primary" if (measure, start) == ("success_rate", "random") else "secondary")
    primary = metrics["ppo"]["random"]["success_rate"]["improvement"]["lyapunov"]
    assert primary["p_difference_holm"] == pytest.approx(0.2)  # Holm's first of 2 questions: 2 x 0.1
    # DDPG: the same three values in another seed order, so P = 0.5 and the CI holds 0.5
    imp = metrics["ddpg"]["origin"]["success_rate"]["improvement"]["lyapunov"]
    assert imp["p"] == 0.5 and imp["p_ci_low"] < 0.5 < imp["p_ci_high"]
    assert imp["verdict"] == "inconclusive" and imp["p_difference"] == 1.0 and imp["mean_diff"] == 0.0
    # training return: z = (R + 150) / 350, R_e = e + seed (+10 PPO), e < 4: AUC = (1.5 + seed + 150) / 350
    auc = metrics["ddpg"]["train"]["return_auc"]["variants"]["none"]
    assert auc["mean"] == round((1.5 + 1 + 150) / 350, 6) and auc["iqm"] == auc["mean"]
    md = (out / "report.md").read_text()
    head, secondary = md.split("### Secondary (exploratory)")
    # the mean difference, the median difference (issue 33), the shift and its interval
    assert "| PPO | lyapunov vs none | success rate from random free start poses | +40.0 pp | +40.0 pp | +40.0 pp [" \
        in head
    assert "| DDPG | lyapunov vs none | success rate from random free start poses | +0.0 pp |" in head
    assert "| PPO | lyapunov vs none | success rate from the ROBOTIS origin | +40.0 pp |" in secondary
    assert "**inconclusive (~" in head and "seeds a side for 80% power, " in head and "assurance)** | 3 vs 3 |" in head
    assert "success rate: ±3.0 pp: 3 pp, twice the binomial sd" in head  # the margin and why
    assert "## Evaluation from the ROBOTIS origin" in md
    assert "## Evaluation from random free start poses" in md
    with open(out / "results/verdicts_primary.csv") as fh:
        assert [(r["algo"], r["group"], r["measure"]) for r in csv.DictReader(fh)] == [
            ("ppo", "random", "success_rate"), ("ddpg", "random", "success_rate")]
    with open(out / "results/verdicts_secondary.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2 * (3 * 2 + 1) - 2
    # trajectories: each variant's median and worst seed by the primary measure
    for variant in ("ppo-none", "ddpg-lyapunov"):
        for role in ("median", "worst"):
            assert f"(results/trajectories_{variant}_random_{role}.png)" in md
    assert "ppo-none, from random free start poses: worst seed by the primary measure: seed 0" in md
    assert "ppo-none, from random free start poses: median seed by the primary measure: seed 1" in md
    for name in ("improvement", "aggregates_origin", "aggregates_random", "aggregates_train",
                 "profiles_origin", "profiles_random", "profiles_train"):
        assert f"(results/{name}.png)" in md and (out / f"results/{name}.png").stat().st_size > 0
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
    # where to look: the command serving this store and the runs table's link (the UI's model-training view)
    exp_id = run.info.experiment_id
    assert result["mlflow_ui"] == (f"mlflow ui --backend-store-uri {runs.tracking.uri}, then open "
                                   f"http://127.0.0.1:5000/#/experiments/{exp_id}/runs?workflowType=machine_learning")
    assert {"report.md", "metrics.json", "results"} <= {
        a.path for a in client.list_artifacts(run.info.run_id)
    }
    # the same inputs give the same bytes, figures included
    first = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    shutil.rmtree(out)
    report.run(runs)
    assert first == {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def test_four_algorithms_from_the_matrix_get_every_table_figure_and_verdict(tmp_path):
    cfg = make_cfg(tmp_path, "report.matrix.algo=[ppo,ddpg,td3,sac]")
    fake_runs(cfg)
    out = Path(cfg.report.out_dir)
    result = report.run(cfg)
    assert len(result["variants"]) == 8
    metrics = json.loads((out / "metrics.json").read_text())
    assert sorted(metrics) == ["ddpg", "ppo", "sac", "td3"]
    td3 = metrics["td3"]["origin"]["success_rate"]["improvement"]["lyapunov"]
    assert (td3["p"], td3["verdict"], td3["p_difference"]) == (0.0, "inconclusive", 0.1)  # 3 seeds: too few
    assert metrics["sac"]["origin"]["success_rate"]["improvement"]["lyapunov"]["verdict"] == "inconclusive"
    md = (out / "report.md").read_text()
    # 4 algorithms: 4 primary questions, 4 x 7 - 4 secondary ones
    assert "4 in all" in md and "The other 24 questions" in md
    assert "| TD3 | lyapunov vs none | success rate from the ROBOTIS origin |" in md
    with open(out / "results/verdicts_primary.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    with open(out / "results/verdicts_secondary.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4 * (3 * 2 + 1) - 4
    # which algorithm? every pair of the 4 per shaping: 2 x 6 questions, one family
    with open(out / "results/verdicts_algorithm.csv") as fh:
        pairs = [(r["shaping"], r["algo"], r["versus"]) for r in csv.DictReader(fh)]
    assert len(pairs) == 12 and pairs[:3] == [("none", "ppo", "ddpg"), ("none", "ppo", "td3"), ("none", "ppo", "sac")]
    assert "Its 12 questions are a Holm family of their own" in md
    with open(out / "results/table2.csv") as fh:
        assert {row["variant"] for row in csv.DictReader(fh)} == {f"{a}-{s}" for a in ("ppo", "ddpg", "td3", "sac")
                                                                  for s in ("none", "lyapunov")}
    for variant in ("td3-none", "sac-lyapunov"):
        assert (out / f"results/curves/{variant}.csv").is_file()
        assert (out / f"results/trajectories_{variant}_random_worst.png").is_file()


def test_a_matrix_without_the_papers_algorithms_has_no_empty_paper_section(tmp_path):
    # experiment=td3_tuned: TD3 alone, so none of the paper's PPO / DDPG panels exist; the report says so
    # instead of an empty "paper's Figs. 4-5" heading, and keeps every other figure
    cfg = make_cfg(tmp_path, "report.matrix.algo=[td3]")
    fake_runs(cfg)
    out = Path(cfg.report.out_dir)
    assert report.run(cfg)["variants"] == ["td3-lyapunov", "td3-none"]
    md = (out / "report.md").read_text()
    assert "paper's Figs. 4-5)" not in md and "## Reward curves\n" in md
    assert "## All variants" not in md and "(results/reward_all.png)" in md
    assert not list((out / "results").glob("reward_*_rs.png"))
    assert "| TD3 | lyapunov vs none | success rate from the ROBOTIS origin |" in md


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


def test_generalisation_table_from_evaluations_in_other_worlds(tmp_path):
    """evaluate.worlds writes groups <start>.<world>: the report gives them the main table's statistics and a
    train world x eval world table."""
    cfg = make_cfg(tmp_path, "report.matrix.algo=[ppo]")
    fake_runs(cfg)
    png = ROOT / "reports/figures/world.png"
    for c in report.cells(cfg):
        doc = json.loads((c.eval_dir / "eval.json").read_text())
        # in stage 4: half the origin success rate of the train world, with world names recorded
        origin = doc["starts"]["origin"]
        moved = {**origin, **start_entry(origin["successes"] // 2, origin["episode_seed"]), "world": "turtlebot3_stage4"}
        doc["starts"]["origin.turtlebot3_stage4"] = moved
        doc["world"] = "randomized"
        (c.eval_dir / "eval.json").write_text(json.dumps(doc))
        trained = OmegaConf.load(c.run_dir / "config.yaml")  # trained in that world (the report checks eval.json's)
        trained.env.name = "randomized"
        (c.run_dir / "config.yaml").write_text(OmegaConf.to_yaml(trained))
        shutil.copyfile(png, c.eval_dir / "trajectories_origin.turtlebot3_stage4.png")
    out = Path(cfg.report.out_dir)
    report.run(cfg)
    with open(out / "results/generalisation.csv") as fh:
        rows = list(csv.DictReader(fh))
    # 3 groups (origin, random, origin in stage 4) x 2 variants
    assert len(rows) == 6 and {r["train_world"] for r in rows} == {"randomized"}
    stage4 = {r["variant"]: r for r in rows if r["eval_world"] == "turtlebot3_stage4"}
    # IQM of 3 seeds is their mean (a 25% trim of 3 values trims none): none 0.6 / 2, lyapunov 1.0 / 2
    assert float(stage4["ppo-none"]["success_rate_iqm"]) == pytest.approx(0.3)
    assert float(stage4["ppo-lyapunov"]["success_rate_iqm"]) == pytest.approx(0.5)
    assert stage4["ppo-none"]["success_verdict"] == "" and stage4["ppo-lyapunov"]["success_verdict"] == "inconclusive"
    metrics = json.loads((out / "metrics.json").read_text())
    assert "origin.turtlebot3_stage4" in metrics["ppo"]
    md = (out / "report.md").read_text()
    assert "## Generalisation: worlds never trained in" in md
    assert "| randomized | turtlebot3_stage4 | from the ROBOTIS origin | PPO with RS | 3 | 50.0%" in md
    assert (out / "results/trajectories_ppo-none_origin.turtlebot3_stage4_median.png").is_file()


SIX = [0, 1, 2, 3, 4, 5]


@pytest.fixture
def two_arms(tmp_path):
    """experiment=lidar_uniform and lidar_gazebo (PPO without shaping, env.lidar.layout their only difference) on
    seeds 0-5, hand-made: the gazebo arm's success rates 0.25 above the uniform arm's, seed by seed."""
    for arm, shift in (("uniform", 0.0), ("gazebo", 0.25)):
        fake_runs(make_cfg(tmp_path, f"experiment=lidar_{arm}", seeds=SIX), shift)
    return tmp_path


def test_a_contrast_report_decides_between_two_experiments_with_the_reports_verdicts(two_arms):
    cfg = make_cfg(two_arms, "experiment=lidar_layout", seeds=SIX)
    out = Path(cfg.report.out_dir)
    assert out == two_arms / "reports/lidar_layout"
    report.run(cfg)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contrast"] == {"key": "env.lidar.layout", "baseline": "uniform", "treatment": "gazebo"}
    v = metrics["verdicts"]["ppo-none/random/success_rate"]
    # 6 vs 6 seeds, every gazebo one (0.65..0.85) above every uniform one (0.4..0.6): 2 of C(12, 6) = 924 orderings
    # as extreme, two-sided; the only primary, so Holm leaves it
    assert v["family"] == "primary" and v["verdict"] == "gazebo better"
    assert v["p_difference_holm"] == pytest.approx(2 / 924, abs=1e-6)
    # the Hodges-Lehmann shift: the median of the 36 pairwise differences 0.25 + {-0.2, ..., 0.2}
    assert v["shift"] == pytest.approx(0.25, abs=1e-6)
    assert metrics["verdicts"]["ppo-none/train/return_auc"]["family"] == "secondary"
    md = (out / "report.md").read_text()
    assert "Baseline `env.lidar.layout=uniform` (experiment `lidar_uniform`), treatment `env.lidar.layout=gazebo` " \
           "(experiment `lidar_gazebo`)" in md
    assert "| ppo-none | gazebo vs uniform | success rate from random free start poses | +25.0 pp |" in md
    with open(out / "results/means.csv") as fh:
        means = {(r["group"], r["measure"]): r for r in csv.DictReader(fh)}
    row = means[("random", "success_rate")]
    assert float(row["mean_uniform"]) == pytest.approx(0.5) and float(row["mean_gazebo"]) == pytest.approx(0.75)
    with open(out / "results/seeds.csv") as fh:
        assert sum(1 for r in csv.DictReader(fh) if r["group"] == "random" and r["measure"] == "success_rate") == 12
    # seeds that fail, per arm (issue 33): uniform 0.4-0.6 from random starts, all below 0.8; gazebo 0.65-0.85
    with open(out / "results/failing.csv") as fh:
        fail = {r["variant"]: r["failed"] for r in csv.DictReader(fh)}
    assert fail == {"ppo-none uniform": "6", "ppo-none gazebo": "4"} and "## Seeds that fail" in md


def test_contrast_arms_that_differ_in_another_key_are_refused_before_any_write(two_arms):
    cfg = make_cfg(two_arms, "experiment=lidar_layout", seeds=SIX)
    cell = next(c for c in report.cells(with_values(cfg, {"experiment_name": "lidar_gazebo"})) if c.seed == 4)
    doc = OmegaConf.load(cell.run_dir / "config.yaml")
    doc.train.episodes = 500
    (cell.run_dir / "config.yaml").write_text(OmegaConf.to_yaml(doc))
    with pytest.raises(ConfigError) as err:
        report.run(cfg)
    assert str(err.value).startswith("report.contrast = ")
    assert str(err.value).endswith(
        "is invalid: lidar_gazebo's ppo-none seed 4 differs from lidar_uniform's in train.episodes (500 vs 4); "
        "a contrast's arms may differ only in env.lidar.layout and their seeds.")
    assert not (two_arms / "reports/lidar_layout").exists()


def test_contrast_arms_that_do_not_differ_in_the_key_are_refused(two_arms):
    fake_runs(make_cfg(two_arms, "experiment=paper", "report.matrix.algo=[ppo]", "report.matrix.shaping=[none]",
                       seeds=SIX))
    cfg = make_cfg(two_arms, "experiment=lidar_layout", "report.contrast.treatment=paper", seeds=SIX)
    with pytest.raises(ConfigError, match=r"^report.contrast.key = 'env.lidar.layout' is invalid: is 'uniform' in both "
                                          r"arms; the two experiments must differ in it"):
        report.run(cfg)
    for bad, match in (("report.contrast.treatment=lidar_uniform", "must be another experiment than the baseline"),
                       ("~report.contrast.treatment", "must be {key: <dotted config key>, baseline:")):
        with pytest.raises(ConfigError, match=match):
            report.run(make_cfg(two_arms, "experiment=lidar_layout", bad, seeds=SIX))
    assert not (two_arms / "reports/lidar_layout").exists()


POOLED = "report.sources=[{experiment:paper,seed:[0,1,2]},{experiment:replication,seed:[3,4,5]}]"


@pytest.fixture
def two_sources(tmp_path):
    """experiment=paper on seeds 0-2 and experiment=replication on 3-5, as hand-made runs."""
    for overrides, seeds in ((["experiment=paper"], [0, 1, 2]), (["experiment=replication"], [3, 4, 5])):
        fake_runs(make_cfg(tmp_path, *overrides, seeds=seeds))
    return tmp_path


def test_a_pooled_report_reads_both_sources_runs(two_sources):
    cfg = make_cfg(two_sources, "experiment=pooled", POOLED)
    out = Path(cfg.report.out_dir)
    assert out == two_sources / "reports/pooled"
    report.run(cfg)
    metrics = json.loads((out / "metrics.json").read_text())
    imp = metrics["ppo"]["random"]["success_rate"]["improvement"]["lyapunov"]
    # 6 vs 6 seeds, every shaped one above every unshaped one: 2 of C(12, 6) = 924 orderings, p = 0.0022; Holm
    # over the 2 primaries doubles it, still below 5%: the pooled seeds decide what 3 vs 3 could not
    assert (imp["seeds_shaped"], imp["seeds_unshaped"]) == (6, 6)
    assert imp["p_difference"] == pytest.approx(2 / 924, abs=1e-6) and imp["verdict"] == "shaping better"
    md = (out / "report.md").read_text()
    assert "Pooled over experiment `paper` (seeds 0, 1, 2), experiment `replication` (seeds 3, 4, 5)" in md


def test_pooled_sources_with_overlapping_seeds_are_refused_before_any_write(two_sources):
    cfg = make_cfg(two_sources, "experiment=pooled",
                   "report.sources=[{experiment:paper,seed:[0,1,2]},{experiment:replication,seed:[2,3,4]}]")
    with pytest.raises(ConfigError, match=r"^report.sources = .* is invalid: seed 2 is in both paper and "
                                          r"replication: pooled seeds must not overlap"):
        report.run(cfg)
    assert not (two_sources / "reports/pooled").exists()


def test_pooled_sources_whose_configs_differ_are_refused_before_any_write(two_sources):
    cfg = make_cfg(two_sources, "experiment=pooled", POOLED)
    cell = next(c for c in report.cells(cfg) if c.experiment == "replication")
    doc = OmegaConf.load(cell.run_dir / "config.yaml")
    doc.train.episodes = 500
    (cell.run_dir / "config.yaml").write_text(OmegaConf.to_yaml(doc))
    with pytest.raises(ConfigError) as err:
        report.run(cfg)
    assert str(err.value).endswith(
        f"is invalid: replication's {cell.variant} seed {cell.seed} differs from paper's in train.episodes "
        "(500 vs 4); pooled sources may differ only in their seeds.")
    assert not (two_sources / "reports/pooled").exists()


def test_per_variant_seeds_cannot_reenter_a_pooled_report(two_sources):
    # report.variant_seeds would hand every source the same seeds: counted twice, and missing from one source
    cfg = make_cfg(two_sources, "experiment=pooled", POOLED, "+report.variant_seeds.ppo-lyapunov=[0,1,2]")
    with pytest.raises(ConfigError, match=r"^report.variant_seeds = .* is invalid: must be empty in a pooled report"):
        report.run(cfg)
    assert not (two_sources / "reports/pooled").exists()


SEQUENTIAL = dict(method="AdaStop", alpha=0.05, group=3, max_interims=1, permutations=100,
                  interims=[{"interim": 1, "seeds": [0, 1, 2], "variants": ["ppo-none", "ppo-lyapunov", "ddpg-none",
                                                                           "ddpg-lyapunov"], "cells_run": 12,
                             "decisions": {"ppo-lyapunov": "larger", "ddpg-lyapunov": "equal"}}],
                  decisions={"ppo-lyapunov": "shaping better", "ddpg-lyapunov": "inconclusive"})


def test_a_sequential_design_without_every_verdict_is_refused_before_any_write(runs, tmp_path):
    design = report.Sequential(**{**SEQUENTIAL, "decisions": {"ppo-lyapunov": "shaping better"}})
    with pytest.raises(ValueError, match=r"needs a decision .* for every shaped variant; ddpg-lyapunov has none"):
        report.run(runs, sequential=design)
    assert not (tmp_path / "reports").exists()


def test_a_sequential_studys_decisions_are_an_explicit_field_not_nan_p_values(runs):
    # issue 34, item 4: AdaStop's decisions reach the report as an argument (not config keys), and each primary
    # says which method decided it while keeping the fixed design's p-values, never NaN
    from pipeline.report import arms, verdicts
    from pipeline.report.summary import summarise
    from pipeline.report.inputs import load

    design = report.Sequential(**SEQUENTIAL)
    spec = report.spec(runs, design)
    summary = verdicts.decide(runs, summarise(runs, spec, load(runs, spec.cells)))
    primary = {c.question.treated: c for c in summary.comparisons if c.family == "primary"}
    assert {n: (c.verdict, c.decided_by) for n, c in primary.items()} == {
        "ppo-lyapunov": ("shaping better", "AdaStop"), "ddpg-lyapunov": ("inconclusive", "AdaStop")}
    # the fixed design's Holm over the 2 primaries: PPO's 3 vs 3 separated, 2 x 0.1
    assert primary["ppo-lyapunov"].p_difference_adj == pytest.approx(0.2)
    assert all(c.decided_by is None for c in summary.comparisons if c.family == "secondary")
    assert spec.kind == arms.SHAPING and spec.sequential is design
    out = Path(runs.report.out_dir)
    report.run(runs, sequential=design)
    md = (out / "report.md").read_text()
    assert "| PPO | lyapunov vs none | success rate from random free start poses | +40.0 pp |" in md
    # the mean-difference test stays the fixed design's, Holm over the 2 primaries: 2 x 0.1
    assert "| AdaStop | 0.200 | AdaStop (±3.0 pp) | **shaping better** | 3 vs 3 |" in md
    assert "**inconclusive (AdaStop: undecided at its last interim)** | 3 vs 3 |" in md
    assert "| 1 | 0-2 | ppo-none, ppo-lyapunov, ddpg-none, ddpg-lyapunov | 12 | ppo-lyapunov: larger; " \
           "ddpg-lyapunov: equal |" in md
    metrics = json.loads((out / "metrics.json").read_text())
    ppo = metrics["ppo"]["random"]["success_rate"]["improvement"]["lyapunov"]
    assert (ppo["verdict"], ppo["p_difference_holm"], ppo["p_difference"]) == ("shaping better", None, 0.1)


# --- issue 22, item 10: cut or non-strict inputs refused, a killed report's staging folder cleared ---------------

def test_an_episodes_csv_cut_mid_row_is_refused_and_nothing_written(runs, tmp_path):
    path = report.cells(runs)[0].run_dir / "episodes.csv"
    text = path.read_text()
    path.write_text(text[: text.rindex(",") - 2])  # the last row cut inside its wall time
    with pytest.raises(ConfigError, match=r"^train.run_dir = .* is invalid: .*episodes.csv ends mid-row"):
        report.run(runs)
    path.write_text(text.replace("\n3,", "\n", 1))  # a whole row lost: episode 3 skipped
    with pytest.raises(ConfigError, match="skips episodes|fewer fields than its header|not an episodes.csv"):
        report.run(runs)
    assert not (tmp_path / "reports").exists()


def test_an_eval_json_with_nan_is_refused_and_nothing_written(runs, tmp_path):
    path = report.cells(runs)[0].eval_dir / "eval.json"
    path.write_text(path.read_text().replace('"spl": ', '"spl": NaN, "x": ', 1))
    with pytest.raises(ConfigError, match=r"^evaluate.out_dir = .* is invalid: .*eval.json is not strict JSON"):
        report.run(runs)
    assert not (tmp_path / "reports").exists()


def test_a_killed_reports_staging_folder_is_removed_by_the_next_report(runs):
    out = Path(runs.report.out_dir)
    (out / f"{report.STAGING}abc123").mkdir(parents=True)  # as a SIGKILL mid-write leaves it
    (out / "notes").mkdir()  # not ours: stays
    report.run(runs)
    assert not list(out.glob(f"{report.STAGING}*")) and (out / "notes").is_dir() and (out / "report.md").is_file()


# --- issue 35, high item 4: a report refuses incomplete evidence; report and train share locks ---------------------

def test_a_run_cut_at_a_row_boundary_is_refused_naming_its_cell_and_nothing_written(runs, tmp_path):
    cell = report.cells(runs)[1]
    path = cell.run_dir / "episodes.csv"
    text = path.read_text()
    path.write_text("".join(text.splitlines(keepends=True)[:3]))  # 2 of 4 episodes: a whole file, a short run
    with pytest.raises(ConfigError, match=rf"^train.run_dir = '{cell.run_dir}' is invalid: cell {cell.variant} seed "
                       rf"{cell.seed} holds 2 episodes .* asks for train.episodes = 4"):
        report.run(runs)
    path.write_text(text)
    (cell.run_dir / "run.json").write_text(json.dumps({"run_id": "x", "run_dir": str(cell.run_dir), "seed": cell.seed,
                                                        "tracking_uri": "sqlite:///mlflow.db",
                                                        "finished": {"episodes": 5, "env_steps": 50}}))
    with pytest.raises(ConfigError, match=r"run.json says its run finished with 5 episodes, but it holds 4"):
        report.run(runs)
    (cell.run_dir / "run.json").unlink()
    doc = json.loads((cell.eval_dir / "eval.json").read_text())
    (cell.eval_dir / "eval.json").write_text(json.dumps({**doc, "world": "turtlebot3_stage3"}))
    with pytest.raises(ConfigError, match=r"^evaluate.out_dir = .* trained with world 'turtlebot3_stage2' and its "
                       r"eval.json evaluated world 'turtlebot3_stage3'"):
        report.run(runs)
    (cell.eval_dir / "eval.json").write_text(json.dumps({**doc, "seed": cell.seed + 1}))
    with pytest.raises(ConfigError, match=rf"trained with seed {cell.seed} and its eval.json evaluated seed"):
        report.run(runs)
    assert not (tmp_path / "reports").exists()


def test_report_and_train_exclude_each_other_and_two_reports_one_out_dir(runs, tmp_path):
    from pipeline.lock import one_writer, readers

    cell = report.cells(runs)[0]
    with one_writer(cell.run_dir, "train.run_dir"):  # a train (train.overwrite=true) rewriting the cell
        with pytest.raises(ConfigError, match=rf"^train.run_dir = '{cell.run_dir}' is invalid: another process "
                           rf"\(pid {os.getpid()}\) is writing it"):
            report.run(runs)
    assert not (tmp_path / "reports").exists()
    with readers([(cell.eval_dir, "evaluate.out_dir")]):  # a report reading the cell: its writers wait
        with pytest.raises(ConfigError, match=r"^evaluate.out_dir = .* another process is reading or writing it"):
            with one_writer(cell.eval_dir, "evaluate.out_dir"):
                pass
    out = Path(runs.report.out_dir)
    with one_writer(out, "report.out_dir", note_pid=False):  # the first report, mid-write
        (out / f"{report.STAGING}first").mkdir()
        with pytest.raises(ConfigError, match=r"^report.out_dir = .* another process is reading or writing it"):
            report.run(runs)
        assert sorted(p.name for p in out.iterdir()) == [f"{report.STAGING}first"]  # the first's, untouched
    report.run(runs)  # released: it goes ahead (and clears what a killed report left)
    assert (out / "report.md").is_file() and not list(out.glob(f"{report.STAGING}*"))


# --- issue 34: one report path (item 4), one file per experiment (item 7) -------------------------------------------

def test_main_and_contrast_reports_are_arms_specifications_through_one_path(two_arms, tmp_path):
    from pipeline.report import arms, verdicts
    from pipeline.report.inputs import load
    from pipeline.report.summary import summarise

    cfg = make_cfg(two_arms, "experiment=lidar_layout", seeds=SIX)
    spec = report.spec(cfg)
    # a contrast: an arm per (variant, experiment), named by the key's value; one question per variant
    assert spec.kind == arms.CONTRAST and list(spec.arms) == ["ppo-none uniform", "ppo-none gazebo"]
    assert [(q.treated, q.baseline, q.subject, q.treatment, q.control) for q in spec.questions] == [
        ("ppo-none gazebo", "ppo-none uniform", "ppo-none", "gazebo", "uniform")]
    assert {c.experiment for c in spec.arms["ppo-none gazebo"]} == {"lidar_gazebo"}
    summary = verdicts.decide(cfg, summarise(cfg, spec, load(cfg, spec.cells)))
    # the same Summary as the main report's: every arm with its runs and curves, scores keyed by arm
    assert list(summary.variants) == list(spec.arms) and summary.variants["ppo-none gazebo"].curves.shape == (6, 4)
    primary = next(c for c in summary.comparisons if c.family == "primary")
    assert primary.verdict == "shaping better" and primary.decided_by is None  # named "gazebo better" in the text
    assert primary.p_difference_adj == pytest.approx(2 / 924)
    # the main report: an arm per variant, a question per shaping of an algorithm with a `none` run
    main = make_cfg(tmp_path / "main")
    fake_runs(main)
    s = report.spec(main)
    assert s.kind == arms.SHAPING and list(s.arms) == ["ppo-none", "ppo-lyapunov", "ddpg-none", "ddpg-lyapunov"]
    assert [(q.treated, q.baseline, q.title, q.between) for q in s.questions] == [
        ("ppo-lyapunov", "ppo-none", "PPO", "shaping"), ("ddpg-lyapunov", "ddpg-none", "DDPG", "shaping"),
        # and which algorithm? (issue 33) per shaping, PPO against DDPG
        ("ppo-none", "ddpg-none", "w/o RS", "algorithm"), ("ppo-lyapunov", "ddpg-lyapunov", "with RS", "algorithm")]


def test_every_report_renders_its_tables_through_the_shared_macros():
    from benchmarks import common
    from pipeline.report import markdown

    templates = sorted((ROOT / "pipeline/report/templates").glob("*.md.j2"))
    assert {t.name for t in templates} == {"report.md.j2", "contrast.md.j2", "macros.md.j2", "shaping_verdicts.md.j2",
                                           "contrast_verdicts.md.j2"}
    for t in templates:
        if t.name != "macros.md.j2":
            assert t.read_text().startswith('{%- import "macros.md.j2" as macros -%}'), t.name
            assert "macro " not in t.read_text(), f"{t.name} defines its own macro"
    # no markdown table written by hand anywhere in the pipeline: the macro is the one renderer
    for path in (ROOT / "pipeline").rglob("*.py"):
        assert '" | ".join(' not in path.read_text(), path
    assert common.markdown_table(["a", "b"], [[1, 2.5]]) == "| a | b |\n| --- | ---: |\n| 1 | 2.5 |"
    assert markdown.table(["a"], [["x"], ["y"]], ["---"]) == "| a |\n|---|\n| x |\n| y |"


def test_an_experiment_is_one_file_its_matrix_in_it():
    import yaml

    from pipeline.params import compose

    assert not (CONF_DIR / "report/matrix").exists()
    assert "defaults" not in yaml.safe_load((CONF_DIR / "report/default.yaml").read_text())
    default = yaml.safe_load((CONF_DIR / "report/default.yaml").read_text())["matrix"]
    declared = {}
    for path in sorted((CONF_DIR / "experiment").glob("*.yaml")):
        doc = yaml.safe_load(path.read_text())
        declared[path.stem] = (doc.get("report") or {}).get("matrix")
    assert declared["smoke"] == {"seed": [0]} and declared["four_algos"]["algo"] == ["ppo", "ddpg", "td3", "sac"]
    for name in ("smoke", "four_algos", "lidar_layout", "td3_tuned_replication", "paper"):
        # an experiment's own matrix keys over the default's (td3_tuned_replication inherits td3_tuned's algo)
        want = {**default, **(declared.get("td3_tuned") if name == "td3_tuned_replication" else {}),
                **(declared[name] or {})}
        assert compose([f"experiment={name}"])["report"]["matrix"] == want, name


# --- issue 33: which algorithm? --------------------------------------------------------------------------------------

def test_which_algorithm_is_asked_per_shaping_in_a_holm_family_of_its_own(tmp_path):
    cfg = make_cfg(tmp_path, seeds=SIX)
    fake_runs(cfg)
    out = Path(cfg.report.out_dir)
    report.run(cfg)
    with open(out / "results/verdicts_algorithm.csv") as fh:
        rows = {r["shaping"]: r for r in csv.DictReader(fh)}
    # from random starts: PPO shaped 0.9 on all 6 seeds, DDPG shaped 0.4-0.6: fully separated, 2 of C(12, 6) = 924
    # orderings as extreme, two-sided; Holm over the family's 2 questions doubles the smaller p
    lyap = rows["lyapunov"]
    assert (lyap["algo"], lyap["versus"], lyap["group"], lyap["measure"]) == ("ppo", "ddpg", "random", "success_rate")
    assert float(lyap["p_difference"]) == pytest.approx(2 / 924, abs=1e-6)
    assert float(lyap["p_difference_holm"]) == pytest.approx(4 / 924, abs=1e-6) and lyap["verdict"] == "first better"
    # without shaping both have 0.4, 0.5, 0.6 on every three seeds: no difference, U test p = 1
    assert float(rows["none"]["p_difference"]) == 1.0 and rows["none"]["verdict"] == "inconclusive"
    md = (out / "report.md").read_text()
    assert "## Which algorithm?" in md and "Its 2 questions are a Holm family of their own" in md
    assert "| with RS | PPO vs DDPG | success rate from random free start poses | +40.0 pp |" in md
    assert "**PPO better** | 6 vs 6 |" in md
    versus = json.loads((out / "metrics.json").read_text())["ppo"]["random"]["success_rate"]["versus"]
    assert versus["lyapunov"]["ddpg"]["verdict"] == "first better"
    # the shaping families are untouched: still 2 primaries (one per algorithm), 12 secondaries
    assert "2 in all" in md and "The other 12 questions" in md
    # seeds that fail (issue 33): PPO unshaped 0.4-0.6 from random starts on all 6 seeds, below 0.8: 6 of 6, the
    # exact interval's lower end solves p^6 = 0.025; PPO shaped 0.9 on every seed: 0 of 6
    with open(out / "results/failing.csv") as fh:
        fail = {r["variant"]: r for r in csv.DictReader(fh)}
    assert (fail["ppo-none"]["failed"], fail["ppo-lyapunov"]["failed"]) == ("6", "0")
    assert float(fail["ppo-none"]["share_ci_low"]) == pytest.approx(0.025 ** (1 / 6), abs=1e-6)
    assert float(fail["ppo-lyapunov"]["share_ci_high"]) == pytest.approx(1 - 0.025 ** (1 / 6), abs=1e-6)
    # 6 seeds: [min, max] holds 90% of seeds with 1 - (6 * 0.9^5 - 5 * 0.9^6) = 11.4% confidence only
    assert fail["ppo-none"]["tolerance_reached"] == "False"
    assert float(fail["ppo-none"]["tolerance_confidence"]) == pytest.approx(1 - (6 * 0.9**5 - 5 * 0.9**6), abs=1e-6)
    assert "## Seeds that fail" in md and "| PPO w/o RS | 6 | 6 (100%) [54.07%, 100%] | [40.0%, 60.0%] (min to max: " \
        "11.43% confidence) |" in md
