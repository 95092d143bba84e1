"""Trained policies as MLflow models: the ONNX policy with a pyfunc flavor, registered as lyapnav-<algo>-<shaping>.

    policy = mlflow.pyfunc.load_model("models:/lyapnav-ppo-lyapunov/latest")
    policy.predict(obs)["actions"]          # obs float32 [N, 26] -> actions [N, 2]

The ONNX flavor is loaded by onnxruntime: the model is a graph of tensors, with nothing in it to execute (a
python_model flavor would be cloudpickled code). Its signature is obs [-1, num_obs] -> actions [-1, 2].
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.config import ConfigError
from pipeline.tracking import retry, mask_uri

MODES = {"register": "log the model and register it as lyapnav-<algo>-<shaping>", "log": "log it only",
         "none": "neither"}
ARTIFACT = "policy"
"""The model's name in its run: runs:/<run_id>/policy."""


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

    example = np.asarray(example, dtype=np.float32)
    # onnxruntime's CUDA provider is absent from its CPU wheel: name the CPU one so loading does not warn
    with on_store(uri):
        info = mlflow.onnx.log_model(
            onnx.load(str(onnx_path)), name=ARTIFACT, run_id=run_id, signature=signature(example.shape[1], num_actions),
            input_example=example, save_as_external_data=False, onnx_execution_providers=["CPUExecutionProvider"],
        )
        if name is None:
            return None
        # seeds of one variant register in parallel on one SQLite file: retry a "database is locked"
        version = retry(lambda: mlflow.register_model(info.model_uri, name, tags=tags))
    return str(version.version)


class PyfuncPolicy:
    """A loaded MLflow model as the evaluator's policy: obs tensor [N, num_obs] -> actions tensor [N, 2]."""

    def __init__(self, model: Any, run_id: str | None):
        self.model, self.run_id = model, run_id

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.model.predict(obs.detach().cpu().numpy().astype(np.float32, copy=False))
        actions = out["actions"] if isinstance(out, dict) else out
        return torch.as_tensor(np.asarray(actions), dtype=torch.float32)


def load_policy_model(uri: str, model_uri: str, num_obs: int, key: str = "evaluate.model_uri") -> PyfuncPolicy:
    """The model at `model_uri` (models:/<name>/<version|latest>, runs:/<run_id>/policy, ...) from store `uri`.

    Raises:
        ConfigError: One sentence naming `key`, if the model cannot be loaded or does not take [N, num_obs].
    """
    import mlflow

    shown = mask_uri(model_uri)
    hint = "name a model such as models:/lyapnav-ppo-lyapunov/latest or runs:/<run_id>/policy in tracking.uri"
    if not isinstance(model_uri, str) or not model_uri:
        raise ConfigError(f"{key} = {model_uri!r} is invalid: {hint}.")
    try:
        with on_store(uri):
            model = mlflow.pyfunc.load_model(model_uri)
    except Exception as err:  # MlflowException (unknown name, version, run), OSError, onnxruntime errors
        first = mask_uri(" ".join(str(err).split()))[:240].rstrip(".")
        raise ConfigError(f"{key} = {shown!r} is invalid: it cannot be loaded ({first}); {hint}.") from None
    schema = model.metadata.get_input_schema()
    shape = tuple(schema.inputs[0].shape) if schema is not None and schema.is_tensor_spec() else None
    if shape is None or len(shape) != 2 or shape[1] != num_obs:
        raise ConfigError(f"{key} = {shown!r} is invalid: its input is {shape}, not (-1, {num_obs}) as this "
                          f"env's observations; name a lyapnav policy model.")
    return PyfuncPolicy(model, model.metadata.run_id)
