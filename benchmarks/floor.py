"""The arithmetic floor of training: the matrix products a trainer really runs, timed alone at their own layouts.

    from benchmarks.floor import MatmulLog, replay_seconds
    with MatmulLog() as log:
        trainer.advance()                      # one iteration: rollout or vector steps, updates, targets
    floor_s = replay_seconds(log.calls)        # those products alone, on this core
    log.flops                                  # 2 m k n summed over every product, forward and backward

Counting is done by intercepting the ATen calls (a TorchDispatchMode, as torch.utils.flop_counter does), so it is
the configured networks, batch sizes and epochs as they ran: forward passes while acting, the update's forward
and backward, the target networks' passes. Only the products are counted: the element-wise work, optimizer and
buffers are what the measured time adds above the floor. Replaying each distinct shape alone (min over repeats,
fresh random operands in the same shapes and strides, the same dtype and thread count) gives this core's matmul
rate at exactly those products.
"""

from __future__ import annotations

import time
from collections import Counter

import torch
from torch.utils._python_dispatch import TorchDispatchMode

aten = torch.ops.aten
# op -> (operands that are the product's two factors, by argument index); addmm / baddbmm add a third first
_PRODUCTS = {aten.mm.default: (0, 1), aten.addmm.default: (1, 2), aten.bmm.default: (0, 1),
             aten.baddbmm.default: (1, 2)}

Layout = tuple[tuple[int, ...], tuple[int, ...]]
"""A factor's shape and strides: autograd's backward multiplies transposed views, which run at their own speed."""
Call = tuple[str, Layout, Layout, torch.dtype]
"""One product: "mm" or "bmm", the two factors' layouts, their dtype."""


def product_flops(a: tuple[int, ...], b: tuple[int, ...]) -> int:
    """Multiply-adds x 2 of a [.., m, k] @ [.., k, n] product: 2 m k n (times the batch of a bmm)."""
    batch = a[0] if len(a) == 3 else 1
    return 2 * batch * a[-2] * a[-1] * b[-1]


class MatmulLog(TorchDispatchMode):
    """Every matrix product dispatched while active (autograd's backward included), by shape."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter[Call] = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        which = _PRODUCTS.get(func)
        if which is not None:
            a, b = (args[i] for i in which)
            self.calls[("bmm" if a.dim() == 3 else "mm", _layout(a), _layout(b), a.dtype)] += 1
        return func(*args, **(kwargs or {}))

    @property
    def flops(self) -> int:
        return sum(n * product_flops(a[0], b[0]) for (_, a, b, _), n in self.calls.items())


def _layout(t: torch.Tensor) -> Layout:
    return tuple(t.shape), tuple(t.stride())


def _operand(layout: Layout, dtype: torch.dtype) -> torch.Tensor:
    """Random numbers in `layout` (a transposed view stays one), over storage of just the size it spans."""
    shape, stride = layout
    span = 1 + sum((n - 1) * s for n, s in zip(shape, stride, strict=True) if n > 0)
    return torch.randn(span).to(dtype).as_strided(shape, stride)


def replay_seconds(calls: Counter[Call], repeats: int = 5, min_calls: int = 20) -> float:
    """Wall seconds that `calls` take run alone on this core: per distinct shape the fastest of `repeats` timed
    loops (at least `min_calls` products each, after one warm-up loop), times how often it was called."""
    total = 0.0
    with torch.inference_mode():
        for (kind, sa, sb, dtype), n in calls.items():
            a, b = _operand(sa, dtype), _operand(sb, dtype)
            run = torch.bmm if kind == "bmm" else torch.mm
            k = max(n, min_calls)
            best = float("inf")
            for r in range(repeats + 1):
                t0 = time.perf_counter()
                for _ in range(k):
                    run(a, b)
                if r:  # the first loop warms caches and the allocator
                    best = min(best, (time.perf_counter() - t0) / k)
            total += best * n
    return total
