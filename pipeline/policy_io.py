"""Policy files: policy.pt (TorchScript) and policy.onnx (one self-contained file, dynamic batch axis).

Both algorithms export through `export_policy`, and every reader loads through `load_policy`, which turns a
missing, truncated or foreign file into one sentence (a ConfigError) instead of a traceback.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from pathlib import Path

import torch

from envs.config import ConfigError
from envs.atomic import staged


def load_policy(path: str | os.PathLike, key: str = "evaluate.run_dir") -> torch.jit.ScriptModule:
    """The TorchScript policy at `path` (obs [N, num_obs] -> actions [N, 2]), on the CPU, in eval mode.

    Raises:
        ConfigError: One sentence naming `key` and the file, if it is missing, truncated or not TorchScript.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{key} = {str(path.parent)!r} is invalid: it holds no trained policy ({path.name}); "
                          "train it first with python -m pipeline.train, or name a finished train run dir.")
    try:
        policy = torch.jit.load(str(path), map_location="cpu")
    except Exception:  # torch raises RuntimeError, ValueError or zipfile errors for a torn or foreign file
        raise ConfigError(f"{key} = {str(path.parent)!r} is invalid: {path} is not a TorchScript policy "
                          "(truncated or corrupt); train the run again with train.overwrite=true.") from None
    return policy.eval()


def export_onnx(policy: torch.nn.Module, num_obs: int, path: str | os.PathLike) -> None:
    """Write `policy` as ONNX at `path`: weights inline (no .data file beside it), any batch size.

    Input "obs" [batch, num_obs], output "actions" [batch, num_actions].
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    policy = policy.cpu().eval()
    # the exporter may write side files next to its target: export in a scratch folder, move the one file
    # (its progress lines and optimizer log records would land on stdout, where a stage prints its result)
    logging.disable(logging.WARNING)
    try:
        with staged(path.parent, only=(path.name,)) as tmp, warnings.catch_warnings(), \
                contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            # the TorchScript exporter: ~15 ms a policy after its first; dynamo's rebuilds its operator registry
            # on every call (~1.8 s, ~5 s the first), a fixed cost of every train run
            torch.onnx.export(
                policy, (torch.zeros(2, num_obs),), str(tmp / path.name), input_names=["obs"], output_names=["actions"],
                opset_version=18, dynamo=False, dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
                verbose=False,
            )
    finally:
        logging.disable(logging.NOTSET)


def export_policy(policy: torch.nn.Module, num_obs: int, out_dir: str | os.PathLike) -> None:
    """Write the deterministic `policy` (obs -> actions) as out_dir/policy.pt (TorchScript) and policy.onnx."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policy = policy.cpu().eval()
    torch.jit.script(policy).save(str(out / "policy.pt"))
    export_onnx(policy, num_obs, out / "policy.onnx")


__all__ = ["ConfigError", "export_onnx", "export_policy", "load_policy"]
