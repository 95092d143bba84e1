"""The step's pure part, `NavVecEnv.advance`, compiled ahead of time by AOTInductor: one call instead of ~145 ops.

    env = envs.make(cfg, 1, "batched")
    compile_step(env)        # env.step now runs the compiled advance; resets and bookkeeping stay eager

Why AOTInductor and not torch.compile: at one env a step is ~145 tiny ops (~3.5 us of dispatch each), and a
torch.compile'd call costs ~40 us of guards and wrapper on this CPU even for `x * 2 + 1`, while a loaded
AOTInductor package's `loader.run` costs ~2 us (benchmarks/compiled_step.py measures the step both ways).

What is compiled is the one task: torch.export traces `advance` itself (motion, the batched engine's cast,
reward, ends, observation), so there is no second copy to keep equal. Inductor fuses and reorders float math,
so its numbers match eager to float32 rounding (~1e-6), not bit for bit; nothing in training uses it, and the
gymnasium env and the adapters take it only when asked (`compile=True`). A test holds it to eager step by step.

The package is built once per (world's shapes, N, torch, CPU vector ISA) and kept in a cache directory that
only this user can write (a package is a shared library: loading one from a directory others can write would
run their code), so a second env, seed or process loads it in ~0.1 s instead of compiling it again.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import torch
import torch.utils._pytree as pytree

from envs.atomic import staged
from envs.config import ConfigError, require
from envs.nav_env import NavVecEnv, StepIn, StepOut


def default_cache_dir() -> Path:
    """$LYAPNAV_CACHE, else $XDG_CACHE_HOME/lyapnav, else ~/.cache/lyapnav; the kernels go under step_kernels/."""
    root = os.environ.get("LYAPNAV_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / \
        "lyapnav"
    return Path(root) / "step_kernels"


class _Advance(torch.nn.Module):
    """env.advance as a module torch.export can trace; its outputs flat (StepOut, its log terms spread)."""

    def __init__(self, env: NavVecEnv):
        super().__init__()
        self.env = env

    def forward(self, s: StepIn, actions: torch.Tensor, noise: torch.Tensor | None):
        out = self.env.advance(StepIn(*s), actions, noise)
        return (*out[:-1], *out.log)


def _inputs(env: NavVecEnv) -> tuple:
    s = env._step_in()
    # the noise's example is zeros: compiling draws nothing from the env's generator
    noise = torch.zeros(env.num_envs, env.beams) if env.noise_std > 0 else None
    return (tuple(s), torch.zeros(env.num_envs, 2), noise)


def _private(path: Path) -> None:
    """A directory or file this user owns and nobody else may write, else one sentence naming it."""
    st = path.stat()
    require(st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH), "step kernel cache", str(path),
            "must be owned by this user and writable by nobody else (a compiled step is code it loads)")


class CompiledAdvance:
    """`advance` of one env as a loaded AOTInductor package; called as env.advance is."""

    def __init__(self, env: NavVecEnv, cache_dir: Path | None = None):
        from envs import BACKENDS  # the engines by the name a user gave (envs/__init__ imports this module lazily)

        backend = next((k for k, v in BACKENDS.items() if type(env) is v), type(env).__name__)
        require(env.pure_lidar, "backend", backend, "must be batched to compile the step: pybullet's LiDAR is its "
                "own C++ engine, read body by body")
        require(env.device.type == "cpu", "device", str(env.device), "must be cpu to compile the step")
        cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        try:
            cache.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"step kernel cache = {str(cache)!r} is invalid: it cannot be created ({e.strerror}); "
                              "set LYAPNAV_CACHE to a directory of this user's.") from None
        _private(cache)
        # traced on copies made outside inference mode: an env already stepped in it holds inference tensors
        with torch.inference_mode(False), torch.no_grad():
            example = pytree.tree_map(lambda t: t.clone() if isinstance(t, torch.Tensor) else t, _inputs(env))
            program = torch.export.export(_Advance(env), example, strict=False)
        self.key = _key(program, env.num_envs)
        self.path = cache / f"{self.key}.pt2"
        self.built = not self.path.exists()
        if self.built:  # compiled in a scratch folder beside it, then renamed: a reader finds a whole package or none
            with staged(cache, only=(self.path.name,)) as tmp:
                torch._inductor.aoti_compile_and_package(program, package_path=str(tmp / self.path.name))
        _private(self.path)
        self.loader = torch._inductor.aoti_load_package(str(self.path)).loader
        self.n_log = len(env.reward.names)
        # the package takes its inputs in torch.export's flattened order, written out by hand in _flat (a pytree
        # walk costs ~45 us a step, a third of it): checked once on the traced example
        leaves = [t for t in pytree.tree_leaves(example) if t is not None]
        flat = _flat(StepIn(*example[0]), *example[1:])
        if len(flat) != len(leaves) or any(a is not b for a, b in zip(flat, leaves)):
            raise RuntimeError("the compiled step's inputs are not in torch.export's order (envs/step_kernel._flat)")

    def __call__(self, s: StepIn, actions: torch.Tensor, noise: torch.Tensor | None) -> StepOut:
        outs = self.loader.run(_flat(s, actions, noise))
        head = len(outs) - self.n_log
        return StepOut(*outs[:head], tuple(outs[head:]))


def _flat(s: StepIn, actions: torch.Tensor, noise: torch.Tensor | None) -> list[torch.Tensor]:
    """The package's inputs: the state's tensors in StepIn's order (a layout's in its dict's), actions, noise."""
    out = [*s[:-1], *(s.layout.values() if s.layout is not None else ()), actions]
    return out if noise is None else [*out, noise]


def _key(program: torch.export.ExportedProgram, n: int) -> str:
    """What the compiled code depends on: the traced graph, its constants, the env count, torch and the CPU's
    vector ISA inductor compiles for."""
    from torch._inductor.cpu_vec_isa import pick_vec_isa

    h = hashlib.sha256()
    h.update(f"{torch.__version__}|{pick_vec_isa()}|{n}|{program.call_spec}".encode())
    h.update(program.graph_module.code.encode())
    for name, t in sorted({**program.constants, **program.state_dict}.items()):
        if isinstance(t, torch.Tensor):
            h.update(name.encode())
            h.update(str((t.dtype, tuple(t.shape))).encode())
            h.update(t.detach().contiguous().cpu().numpy().tobytes())
    return h.hexdigest()[:32]


def compile_step(env: NavVecEnv, cache_dir: Path | None = None) -> CompiledAdvance:
    """Make env.step run its pure part compiled (built, or loaded from the cache); returns the compiled part."""
    kernel = CompiledAdvance(env, cache_dir)
    env._advance = kernel
    return kernel
