"""What a run's numbers depend on besides its config and seed: the machine's CPU and the kernels torch runs on it.

Same config + seed on the same machine gives the same numbers (tests hold it); on another CPU, torch's vectorised
kernels (its dispatch ISA) and MKL's code paths (picked per CPU vendor and model) can round differently, and a
training's small differences grow into other episodes. So train writes this record into run.json, and two runs can be
told apart by machine before their numbers are compared.
"""

from __future__ import annotations

import platform
import re
from functools import cache

import torch


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:  # Linux: the model as the kernel names it
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _blas() -> str:
    # the BLAS and its build, from torch's own report (MKL on the x86 CPU wheels)
    m = re.search(r"^(Intel\(R\) (?:oneAPI )?Math Kernel Library Version [^\n]*?)(?: for |\n|$)",
                  torch.__config__.parallel_info(), re.M)
    return m.group(1) if m else "not MKL"


@cache
def machine() -> dict[str, str]:
    """{"cpu", "isa", "blas", "torch"}: the CPU model, the vector ISA torch dispatches its kernels for (what
    ATEN_CPU_CAPABILITY would name), the BLAS build, torch's version."""
    return {"cpu": _cpu(), "isa": torch.backends.cpu.get_cpu_capability(), "blas": _blas(), "torch": torch.__version__}
