"""The tune stage on the smoke experiment: a study, its resumption, pruning, two workers, bad input."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient
from optuna.trial import TrialState

from envs.config import CONF_DIR, ConfigError
from pipeline import tune

ROOT = Path(__file__).resolve().parents[2]
STUDY = "eta-ppo-lyapunov-smoke"
# a trial trains 8 smoke episodes, evaluated on 8 batched episodes at episode 4 and at the end
SMOKE = ("experiment=smoke", "train.progress=false", "tune.budget.episodes=8", "tune.budget.report_every=4",
         "tune.eval.episodes=8")


def paths(tmp: Path) -> list[str]:
    """Overrides that keep every output of a study inside `tmp`."""
    return [f"artifacts_dir={tmp / 'artifacts'}", f"reports_dir={tmp / 'reports'}",
            f"tracking.uri=sqlite:///{tmp / 'mlflow.db'}", f"tune.storage=sqlite:///{tmp / 'optuna.db'}"]


def tune_cmd(tmp: Path, *overrides: str) -> list[str]:
    return [sys.executable, "-m", "pipeline.tune", *SMOKE, *paths(tmp), *overrides]


def run_tune(tmp: Path, *overrides: str, wait: bool = True):
    """python -m pipeline.tune on the smoke experiment, in tmp."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if not wait:
        return subprocess.Popen(tune_cmd(tmp, *overrides), cwd=tmp, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    return subprocess.run(tune_cmd(tmp, *overrides), cwd=tmp, env=env, capture_output=True, text=True,
                          timeout=300)


def config(tmp: Path, *overrides: str):
    """The composed config, as `python -m pipeline.tune` sees it (for in-process runs and validation)."""
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[*SMOKE, *paths(tmp), *overrides])


def load(tmp: Path) -> optuna.Study:
    return optuna.load_study(study_name=STUDY, storage=f"sqlite:///{tmp / 'optuna.db'}")


def tune_runs(tmp: Path):
    """(client, parent runs, child runs) of the study's MLflow experiment."""
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp / 'mlflow.db'}")
    exp = client.get_experiment_by_name("lyapnav-tune-smoke")
    found = client.search_runs([exp.experiment_id])
    parents = [r for r in found if "mlflow.parentRunId" not in r.data.tags]
    return client, parents, [r for r in found if "mlflow.parentRunId" in r.data.tags]


def done(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    return study.get_trials(states=tune.DONE)


@pytest.fixture(scope="module")
def study3(tmp_path_factory):
    """One 3-trial study, run in this process (shared by the tests that read it, then resumed)."""
    tmp = tmp_path_factory.mktemp("study3")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp)  # MLflow's default artifact root is ./mlruns
        return tmp, tune.run(config(tmp, "tune.n_trials=3"))


def test_three_trial_study_writes_reports_and_nested_mlflow_runs(study3):
    tmp, result = study3
    study = load(tmp)
    trials = done(study)
    assert [t.number for t in trials] == [0, 1, 2] and all(t.state == TrialState.COMPLETE for t in trials)
    assert trials[0].params == {"eta": 0.4}  # the enqueued paper value runs first
    assert len({t.params["eta"] for t in trials}) == 3 and all(0 <= t.params["eta"] <= 1 for t in trials)
    assert len({t.user_attrs["run_dir"] for t in trials}) == 3

    out = tmp / "reports" / "tuning" / STUDY
    best = json.loads((out / "best.json").read_text())
    top = max(trials, key=lambda t: t.value)
    assert best["best"]["number"] == top.number and best["best"]["params"] == top.params
    assert best["trials"]["complete"] == 3 and best["wall_time_s"] > 0
    assert result["best"]["params"] == top.params and result["trained_here"] == 3
    csv = (out / "trials.csv").read_text().splitlines()
    assert len(csv) == 4 and "params_eta" in csv[0]
    for fig in ("history.png", "intermediate.png", "slice_eta.png"):
        assert (out / fig).stat().st_size > 10_000, fig

    client, parents, children = tune_runs(tmp)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    parent = parents[0]
    assert parent.data.tags["best.eta"] == str(top.params["eta"])
    assert parent.data.metrics["best/objective"] == pytest.approx(top.value)
    assert {a.path for a in client.list_artifacts(parent.info.run_id)} >= {"best.json", "trials.csv"}
    assert len(children) == 3
    by_trial = {int(r.data.tags["optuna.trial"]): r for r in children}
    for t in trials:
        child = by_trial[t.number]
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id and child.info.status == "FINISHED"
        assert float(child.data.params["shaping.eta"]) == pytest.approx(t.params["eta"])
        assert child.data.metrics["tune/objective"] == pytest.approx(t.value)
        # MLflow: at the episode each checkpoint landed on; Optuna: at the multiples of report_every
        steps = sorted(m.step for m in client.get_metric_history(child.info.run_id, "tune/objective"))
        assert len(steps) == 2 and 4 <= steps[0] < 8 and steps[1] == 8
        assert list(t.intermediate_values) == [4, 8]
        assert Path(child.data.tags["lyapnav.run_dir"]) == Path(t.user_attrs["run_dir"]).resolve()


def test_rerun_continues_the_study(study3, monkeypatch):
    tmp, _ = study3
    monkeypatch.chdir(tmp)
    before = {t.number: (t.params, t.value) for t in done(load(tmp))}
    # what a second worker's staging dir looks like while it writes: it is not this worker's to log
    staging = tmp / "reports" / "tuning" / STUDY / "tmp_other_worker"
    staging.mkdir()
    (staging / "best.json").write_text("{")
    assert tune.run(config(tmp, "tune.n_trials=4"))["trained_here"] == 1
    assert tune.run(config(tmp, "tune.n_trials=4"))["trained_here"] == 0  # complete: nothing more to run
    study = load(tmp)
    assert len(optuna.get_all_study_names(f"sqlite:///{tmp / 'optuna.db'}")) == 1
    after = {t.number: (t.params, t.value) for t in done(study)}
    assert sorted(after) == [0, 1, 2, 3] and all(after[k] == v for k, v in before.items())
    client, parents, children = tune_runs(tmp)
    assert len(parents) == 1 and len(children) == 4  # the same parent run, one more child
    logged = {a.path for a in client.list_artifacts(parents[0].info.run_id)}
    assert logged == {"best.json", "trials.csv", "history.png", "intermediate.png", "slice_eta.png"}


def test_bad_config_leaves_an_existing_study_untouched(study3, monkeypatch):
    tmp, _ = study3
    monkeypatch.chdir(tmp)
    db = tmp / "optuna.db"
    digest = hashlib.sha256(db.read_bytes()).hexdigest()
    with pytest.raises(ConfigError, match="tune.space.eta.low"):
        tune.run(config(tmp, "tune.n_trials=9", "tune.space.eta.low=0.9", "tune.space.eta.high=0.1"))
    assert hashlib.sha256(db.read_bytes()).hexdigest() == digest


def test_a_pruner_stops_a_poor_trial(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MLflow's default artifact root is ./mlruns
    # the objective is at most 1 + tie_break: a threshold of 2 prunes at the first evaluation (episode 4)
    cfg = config(tmp_path, "tune.n_trials=1", "tune.enqueue=[]", "tune.pruner.name=threshold",
                 "tune.pruner.threshold.lower=2.0")
    result = tune.run(cfg)
    assert result["trials"]["pruned"] == 1 and result["best"] is None
    (trial,) = load(tmp_path).get_trials()
    assert trial.state == TrialState.PRUNED and list(trial.intermediate_values) == [4]
    _, parents, (child,) = tune_runs(tmp_path)
    assert child.info.status == "KILLED" and child.data.tags["mlflow.parentRunId"] == parents[0].info.run_id
    assert json.loads((tmp_path / "reports" / "tuning" / STUDY / "best.json").read_text())["best"] is None


def test_two_workers_share_one_study(tmp_path):
    procs = [run_tune(tmp_path, "tune.n_trials=4", wait=False) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-3000:]
    trained = [json.loads(out.strip().splitlines()[-1])["trained_here"] for out, _ in outs]
    study = load(tmp_path)
    trials = done(study)
    # n_trials between them: none lost, none run twice, nothing else trained (a surplus trial never trains)
    assert len(trials) == 4 and sum(trained) == 4
    assert all(t.user_attrs.get("surplus") for t in study.get_trials(states=(TrialState.FAIL,)))
    assert len({t.params["eta"] for t in trials}) == 4
    assert len({t.user_attrs["run_id"] for t in trials}) == 4
    assert len({t.user_attrs["run_dir"] for t in trials}) == 4
    _, parents, children = tune_runs(tmp_path)
    assert len(parents) == 1 and len(children) == 4
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}


def test_sampler_is_seeded_per_trial_number():
    def draws(seed: int) -> list[float]:
        study = optuna.create_study(sampler=tune.TrialSeededTPE(seed=seed, n_startup_trials=2))
        study.optimize(lambda t: t.suggest_float("eta", 0.0, 1.0), n_trials=4)
        return [t.params["eta"] for t in study.trials]

    assert draws(0) == draws(0) and draws(0) != draws(1)
    # two trials asked at once (two workers) draw different values
    study = optuna.create_study(sampler=tune.TrialSeededTPE(seed=0))
    a, b = study.ask(), study.ask()
    assert a.suggest_float("eta", 0.0, 1.0) != b.suggest_float("eta", 0.0, 1.0)


@pytest.mark.parametrize("name", sorted(tune.PRUNERS))
def test_every_pruner_builds_from_the_config(tmp_path, name):
    pruner = tune.make_pruner(config(tmp_path, f"tune.pruner.name={name}").tune)
    assert isinstance(pruner, optuna.pruners.BasePruner)


BAD = [
    (("tune.space.eta.low=0.5", "tune.space.eta.high=0.5"), "tune.space.eta.low = 0.5 is invalid: must be"),
    (("tune.space.eta.low=0.8", "tune.space.eta.high=0.2"), "the range is empty or inverted"),
    (("tune.space.eta.high=1.5",), "tune.space.eta.high = 1.5 is invalid: training refuses it"),
    (("tune.space.eta.type=beta",), "tune.space.eta.type = 'beta' is invalid: must be one of categorical"),
    (("shaping=none",), "tune.space.eta.key = 'shaping.eta' is invalid"),
    (("tune.pruner.name=asha",), "tune.pruner.name = 'asha' is invalid: must be one of hyperband, median"),
    (("tune.pruner.median.n_warmup_steps=-1",), "tune.pruner.median"),
    (("tune.n_trials=0",), "tune.n_trials = 0 is invalid: must be an integer > 0"),
    (("tune.n_trials=-3",), "tune.n_trials = -3 is invalid"),
    (("tune.enqueue=[{eta: 2.0}]",), "tune.enqueue[0].eta = 2.0 is invalid"),
    (("tune.objective.tie_break=0.5",), "tune.objective.tie_break = 0.5 is invalid"),
    (("tune.storage=sqlite:////no/such/folder/optuna.db",), "tune.storage = 'sqlite:////no/such/folder/optuna.db'"),
    (("tune.storage=sqlite:///:memory:",), "in-memory SQLite study cannot be shared"),
    (("tune.storage=notadb://x",), "tune.storage = 'notadb://x' is invalid"),
    (("tune.storage=postgresql://u@127.0.0.1:1/optuna",), "the database cannot be opened"),
]


@pytest.mark.parametrize(("overrides", "message"), BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_input_is_one_sentence_and_creates_nothing(tmp_path, monkeypatch, overrides, message):
    monkeypatch.chdir(tmp_path)
    cfg = config(tmp_path, *overrides)
    with pytest.raises(ConfigError) as err:
        tune.run(cfg)
    text = str(err.value)
    assert message in text and "\n" not in text and text.endswith(".")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no storage, MLflow store, run or report


def test_bad_input_exits_2_with_one_line(tmp_path):
    proc = run_tune(tmp_path, "tune.space.eta.low=1.0", "tune.space.eta.high=0.0")
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "tune.space.eta.low = 1.0 is invalid" in lines[0]
    assert not (tmp_path / "optuna.db").exists() and not (tmp_path / "mlflow.db").exists()
