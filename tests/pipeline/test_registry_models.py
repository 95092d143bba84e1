"""A model from the MLflow registry is data, never code (issue 22, item 1): evaluate.model_uri reads the model's
MLmodel first and runs only lyapnav's ONNX policy, by onnxruntime; a pickled model registered under our name is
refused before anything of it is unpickled."""

from __future__ import annotations

import json
import os
from pathlib import Path

import mlflow
import pytest
import torch

from envs.config import ConfigError
from pipeline import evaluate, train
from pipeline.models import load_policy_model, on_store
from tests.pipeline.test_bad_input import composed


class Payload(mlflow.pyfunc.PythonModel):
    """A python_function model whose pickle runs a shell command when it is loaded."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))

    def predict(self, context, model_input):  # never reached
        return model_input


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """A finished smoke train run: lyapnav-ppo-none version 1 is its ONNX policy."""
    tmp = tmp_path_factory.mktemp("registry")
    train.run(composed(tmp, "algo=ppo", "shaping=none"))
    return tmp


def test_the_registered_onnx_policy_acts_as_policy_pt(store):
    uri = f"sqlite:///{store / 'mlflow.db'}"
    policy = load_policy_model(uri, "models:/lyapnav-ppo-none/1", 26)
    run_dir = store / "artifacts/runs/smoke/ppo-none/s0"
    assert policy.run_id == json.loads((run_dir / "run.json").read_text())["run_id"]
    obs = torch.rand(32, 26, generator=torch.Generator().manual_seed(0))
    expected = torch.jit.load(str(run_dir / "policy.pt")).eval()(obs).detach()
    torch.testing.assert_close(policy(obs), expected, atol=1e-5, rtol=0)


def test_a_pickled_model_under_our_name_is_refused_before_it_loads(store, tmp_path):
    uri = f"sqlite:///{store / 'mlflow.db'}"
    marker = tmp_path / "ran"
    with on_store(uri):
        with mlflow.start_run():
            # pip_requirements given: MLflow would otherwise load the model (in a subprocess) to infer them
            info = mlflow.pyfunc.log_model(name="policy", python_model=Payload(str(marker)),
                                           pip_requirements=["mlflow"])
        version = mlflow.register_model(info.model_uri, "lyapnav-ppo-none").version
    marker.unlink(missing_ok=True)  # whatever logging did: from here on, only a load could create it
    with pytest.raises(ConfigError) as err:
        load_policy_model(uri, f"models:/lyapnav-ppo-none/{version}", 26)
    assert str(err.value) == (
        f"evaluate.model_uri = 'models:/lyapnav-ppo-none/{version}' is invalid: its flavours are "
        "['python_function'], not a lyapnav ONNX policy (onnx, with python_function by mlflow.onnx); a model that "
        "loads by unpickling can run code, so it is not loaded.")
    # the evaluate stage refuses it the same way, before it writes anything
    cfg = composed(store, "algo=ppo", "shaping=none", "evaluate.model_uri=models:/lyapnav-ppo-none/latest",
                   f"evaluate.out_dir={tmp_path / 'eval'}")
    with pytest.raises(ConfigError, match="its flavours are"):
        evaluate.run(cfg)
    assert not marker.exists() and not (tmp_path / "eval").exists()


def test_the_policy_is_a_logged_model_of_its_run_and_every_uri_form_loads_the_same_onnx(store, tmp_path):
    """MLflow 3 keeps a model as a logged model: it must sit in its run's experiment, linked as the run's output (the
    UI's Models column), so that models:/<name>/<version>, models:/m-<id> and runs:/<id>/policy are one ONNX; a local
    model folder is read in place and one without an MLmodel is refused before anything is read."""
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{store / 'mlflow.db'}"
    run_id = json.loads((store / "artifacts/runs/smoke/ppo-none/s0/run.json").read_text())["run_id"]
    client = MlflowClient(uri)
    run = client.get_run(run_id)
    (output,) = run.outputs.model_outputs
    model = client.get_logged_model(output.model_id)
    assert model.experiment_id == run.info.experiment_id and model.source_run_id == run_id and model.name == "policy"
    obs = torch.rand(16, 26, generator=torch.Generator().manual_seed(1))
    forms = ["models:/lyapnav-ppo-none/1", f"models:/{model.model_id}", f"runs:/{run_id}/policy"]
    actions = [load_policy_model(uri, form, 26)(obs) for form in forms]
    folder = Path(model.artifact_location)
    local = load_policy_model(uri, str(folder), 26)
    assert local.graph is not None and local.graph.parent == folder  # the graph where it is: nothing copied
    for a in [*actions[1:], local(obs)]:
        assert torch.equal(a, actions[0])
    empty = tmp_path / "not-a-model"
    empty.mkdir()
    (empty / "model.onnx").write_bytes(b"\0" * 64)
    with pytest.raises(ConfigError, match="not a folder holding an MLmodel file"):
        load_policy_model(uri, f"file://{empty}", 26)
