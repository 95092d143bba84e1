"""train.precision: the number format of the learning updates.

fp32 (the default) runs every update in float32. bf16 runs each update (``alg.update()``: its forward passes,
losses and backward) under ``torch.autocast`` with bfloat16, so its matrix products take bfloat16 inputs while
the weights, Adam's state and the Polyak targets stay float32 (autocast never changes a parameter's dtype) and
rollouts, exploration and evaluation run in float32 as before. It pays where the CPU multiplies bfloat16 fast
(AMX: ~4x for the 512x256 layer); ``python benchmarks/train_profile.py --precision fp32 bf16`` measures it on
this machine, and reports/precision/ tests what it does to the results (bf16 against fp32 on the same seeds).
"""

from __future__ import annotations

import contextlib
from typing import ContextManager

import torch

PRECISIONS = {
    "fp32": "every update in float32",
    "bf16": "each update under torch.autocast(bfloat16): bfloat16 matmuls, float32 weights and optimizer state",
}


def update_context(precision: str, device: str | torch.device) -> ContextManager:
    """The context a runner enters around one `alg.update()` call for `precision` (a key of PRECISIONS)."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=torch.bfloat16)
