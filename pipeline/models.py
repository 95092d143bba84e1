"""Trained policies as MLflow models: the ONNX policy with a pyfunc flavor, registered as lyapnav-<algo>-<shaping>.

    policy = mlflow.pyfunc.load_model("models:/lyapnav-ppo-lyapunov/latest")
    policy.predict(obs)["actions"]          # obs float32 [N, 26] -> actions [N, 2]

The ONNX flavor is loaded by onnxruntime: the model is a graph of tensors, with nothing in it to execute (a
python_model flavor would be cloudpickled code). Its signature is obs [-1, num_obs] -> actions [-1, 2].
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.config import ConfigError, require
from pipeline.tracking import check_uri, retry, sqlite_path
from pipeline.uri import redacted, scrub

MODES = {"register": "log the model and register it as lyapnav-<algo>-<shaping>", "log": "log it only",
         "none": "neither"}
ARTIFACT = "policy"
"""The model's name in its run: runs:/<run_id>/policy."""
REQUIREMENTS = ("mlflow", "numpy", "onnx", "onnxruntime")
"""What loading the model imports: its requirements.txt pins these at their installed versions. MLflow would infer
the same list by importing the model in a subprocess, ~3.4 s a logged model."""


def registered_name(algo: str, shaping: str) -> str:
    """The registry entry every seed of one variant adds a version to."""
    return f"lyapnav-{algo}-{shaping}"


@contextmanager
def on_store(uri: str) -> Iterator[None]:
    """MLflow's fluent API (log_model, load_model) on `uri`, for this block only: the process's own URI after."""
    import mlflow

    before = mlflow.get_tracking_uri(), mlflow.get_registry_uri()
    mlflow.set_tracking_uri(uri)
    mlflow.set_registry_uri(uri)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(before[0])
        mlflow.set_registry_uri(before[1])


def signature(num_obs: int, num_actions: int):
    """obs float32 [-1, num_obs] -> actions float32 [-1, num_actions], named as in policy.onnx."""
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    f32 = np.dtype(np.float32)
    return ModelSignature(inputs=Schema([TensorSpec(f32, (-1, num_obs), "obs")]),
                          outputs=Schema([TensorSpec(f32, (-1, num_actions), "actions")]))


def log_policy_model(uri: str, run_id: str, onnx_path: Path, example: np.ndarray, num_actions: int,
                     name: str | None, tags: dict[str, str]) -> str | None:
    """Log policy.onnx into the run as the MLflow model `policy`; register a version of `name` unless None.

    `example` (float32 [n, num_obs], real observations) is the model's input example. Returns the
    registered version, or None when not registered.
    """
    import mlflow
    import onnx

    if name is not None:
        # a run killed after "Created version" and resumed: its version stands, a second one would double it
        existing = registered_version(uri, name, run_id)
        if existing is not None:
            return existing
    from mlflow.entities import LoggedModelStatus
    from mlflow.tracking import MlflowClient

    example = np.asarray(example, dtype=np.float32)
    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    experiment = client.get_run(run_id).info.experiment_id
    model = logged_policy(client, experiment, run_id)
    with on_store(uri):
        if model is None or model.status != LoggedModelStatus.READY:
            # MLflow 3 files a model logged with run_id= and no active run under the process's active experiment
            # (Default), where neither the run's Models column nor runs:/<run_id>/policy looks: create it in the
            # run's own experiment, linked to the run, and log into it
            model = client.create_logged_model(experiment_id=experiment, name=ARTIFACT, source_run_id=run_id)
            # onnxruntime's CUDA provider is absent from its CPU wheel: name the CPU one so loading does not warn
            mlflow.onnx.log_model(
                onnx.load(str(onnx_path)), name=ARTIFACT, run_id=run_id, model_id=model.model_id,
                signature=signature(example.shape[1], num_actions), input_example=example,
                save_as_external_data=False, onnx_execution_providers=["CPUExecutionProvider"],
                pip_requirements=[f"{package}=={metadata.version(package)}" for package in REQUIREMENTS],
            )
        if name is None:
            return None
        # seeds of one variant register in parallel on one SQLite file: retry a "database is locked"
        version = retry(lambda: mlflow.register_model(f"models:/{model.model_id}", name, tags=tags))
    return str(version.version)


def logged_policy(client, experiment: str, run_id: str):
    """The logged model `policy` of run `run_id` in its experiment (a LoggedModel, the newest where a killed run left
    more), or None. A run resumed after its model was logged registers that one rather than logging a second."""
    found = [m for m in client.search_logged_models(experiment_ids=[experiment], filter_string=f"name = '{ARTIFACT}'")
             if m.source_run_id == run_id]
    return max(found, key=lambda m: m.creation_timestamp, default=None)


def registered_version(uri: str, name: str, run_id: str) -> str | None:
    """The version of registry entry `name` that run `run_id` registered, or None."""
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    try:
        found = MlflowClient(tracking_uri=uri, registry_uri=uri).search_model_versions(
            f"name = '{name}' and run_id = '{run_id}'")
    except MlflowException:  # no such registered model yet
        return None
    return str(min(int(v.version) for v in found)) if found else None


class OnnxPolicy:
    """A registered lyapnav policy as the evaluator's policy: obs tensor [N, num_obs] -> actions tensor [N, 2], run
    by onnxruntime from the model's .onnx graph (nothing in it executes Python)."""

    def __init__(self, session: Any, run_id: str | None, graph: Path | None = None):
        self.session, self.run_id = session, run_id
        self.graph = graph
        """The .onnx file it was loaded from where that stays (a local model folder, read in place); None where the
        model was fetched from a store into a temporary folder."""
        self.input = session.get_inputs()[0].name

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.session.run(None, {self.input: obs.detach().cpu().numpy().astype(np.float32, copy=False)})
        return torch.as_tensor(np.asarray(out[0]), dtype=torch.float32)


# the only flavours a lyapnav policy model has (log_policy_model): the ONNX graph, and a pyfunc flavour whose
# loader is mlflow.onnx. Anything else (a python_model's cloudpickle, a sklearn pickle) loads by unpickling,
# which runs whatever code the pickle names: such a model is refused before any of it is read as a model.
ONNX_FLAVOURS = {"onnx", "python_function"}
ONNX_LOADER = "mlflow.onnx"


def _onnx_graph(local: Path, mlmodel: dict[str, Any]) -> Path | None:
    """The .onnx file of a lyapnav ONNX model (inside `local`), or None if the MLmodel is anything else."""
    flavours = mlmodel.get("flavors") if isinstance(mlmodel, dict) else None
    if not isinstance(flavours, dict) or set(flavours) != ONNX_FLAVOURS:
        return None
    pyfunc, onnx_flavour = flavours["python_function"], flavours["onnx"]
    if not isinstance(pyfunc, dict) or pyfunc.get("loader_module") != ONNX_LOADER or not isinstance(onnx_flavour, dict):
        return None
    data = onnx_flavour.get("data")
    path = (local / data).resolve() if isinstance(data, str) else None
    if path is None or not path.is_relative_to(local.resolve()) or path.suffix != ".onnx" or not path.is_file():
        return None
    return path


def _input_shape(mlmodel: dict[str, Any]) -> tuple | None:
    """The first input's tensor shape in the MLmodel's signature (a JSON string), or None."""
    import json

    try:
        inputs = json.loads(mlmodel["signature"]["inputs"])
        return tuple(inputs[0]["tensor-spec"]["shape"])
    except Exception:  # no signature, not a tensor spec
        return None


def load_policy_model(uri: str, model_uri: str, num_obs: int, key: str = "evaluate.model_uri") -> OnnxPolicy:
    """The model at `model_uri` (models:/<name>/<version|latest>, models:/m-<id>, runs:/<run_id>/policy, ...) from
    store `uri`, or a local model folder (a path or file://), read in place.

    A store's model is downloaded into a temporary folder; either way its MLmodel is read as data first: only lyapnav's ONNX policy flavour is accepted, and
    its .onnx graph is run by onnxruntime; mlflow.pyfunc.load_model is never called, so no pickle is ever loaded.

    Raises:
        ConfigError: One sentence naming `key`, if the model cannot be fetched, is not an ONNX policy, or does not
            take [N, num_obs].
    """
    import tempfile

    import mlflow
    import onnxruntime
    import yaml

    shown = redacted(model_uri)
    hint = "name a model such as models:/lyapnav-ppo-lyapunov/latest or runs:/<run_id>/policy in tracking.uri"
    if not isinstance(model_uri, str) or not model_uri:
        raise ConfigError(f"{key} = {model_uri!r} is invalid: {hint}.")
    in_place = local_model(model_uri)
    if in_place is not None:  # a folder here: read where it is (MLflow would copy all of it first), MLmodel first
        require(in_place.is_dir() and (in_place / "MLmodel").is_file(), key, shown,
                "it is a local path, and not a folder holding an MLmodel file (a model folder, e.g. a logged "
                "model's artifacts)")
    else:
        check_uri(uri)
        # MLflow would create an empty store there to look the model up in
        require(not str(uri).startswith("sqlite:///") or sqlite_path(str(uri)).is_file(), key,
                shown, f"tracking.uri = {redacted(uri)!r} holds no MLflow store yet, so no model")
    with tempfile.TemporaryDirectory(prefix="lyapnav-model-") as tmp:
        try:
            if in_place is not None:
                local = in_place
            else:
                with on_store(uri):
                    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=model_uri, dst_path=tmp))
            mlmodel = yaml.safe_load((local / "MLmodel").read_text())
        except Exception as err:  # MlflowException (unknown name, version, run), OSError, no MLmodel
            first = scrub(" ".join(str(err).split()), uri, model_uri)[:240].rstrip(".")
            raise ConfigError(f"{key} = {shown!r} is invalid: it cannot be loaded ({first}); {hint}.") from None
        graph = _onnx_graph(local, mlmodel)
        if graph is None:
            flavours = sorted(mlmodel["flavors"]) if isinstance(mlmodel, dict) and isinstance(
                mlmodel.get("flavors"), dict) else []
            raise ConfigError(f"{key} = {shown!r} is invalid: its flavours are {flavours}, not a lyapnav ONNX "
                              f"policy (onnx, with python_function by {ONNX_LOADER}); a model that loads by unpickling "
                              "can run code, so it is not loaded.")
        shape = _input_shape(mlmodel)
        if shape is None or len(shape) != 2 or shape[1] != num_obs:
            raise ConfigError(f"{key} = {shown!r} is invalid: its input is {shape}, not (-1, {num_obs}) as this "
                              f"env's observations; name a lyapnav policy model.")
        try:
            session = onnxruntime.InferenceSession(str(graph), providers=["CPUExecutionProvider"])
        except Exception as err:  # a corrupt graph
            first = " ".join(str(err).split())[:240].rstrip(".")
            raise ConfigError(f"{key} = {shown!r} is invalid: its ONNX graph does not load ({first}).") from None
    return OnnxPolicy(session, mlmodel.get("run_id"), graph if in_place is not None else None)


def local_model(model_uri: str) -> Path | None:
    """The folder a local model_uri names (a path, or file://), or None for a store's URI (models:/, runs:/, ...)."""
    from urllib.parse import unquote, urlparse

    parsed = urlparse(model_uri)
    if parsed.scheme == "file":
        return Path(unquote(parsed.path))
    return Path(model_uri) if parsed.scheme == "" else None
