"""Helpers shared by the benchmark scripts: subprocess workers, ratio statistics, the report file, profiling.

Every measurement runs in a fresh subprocess (its peak RSS is its own, one torch thread, no state carried
over) that prints one JSON line last; the parent interleaves the sides and prints markdown tables.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import re
import resource
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from pipeline.report import markdown  # the reports' one table renderer

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "reports" / "benchmarks.md"

# one core per process on both sides: BLAS / OpenMP pools would otherwise take both of this machine's cores
THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def pin_threads(threads: int = 1) -> None:
    """`threads` torch threads in this process (intra-op; inter-op one): one core per process by default."""
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set once in this process
        pass


def peak_rss_mb() -> float:
    """This process's peak resident set size in MiB (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_worker(
    argv: Sequence[str], timeout: float, inprocess: Callable[[list[str]], None] | None = None
) -> dict[str, Any]:
    """Run `python <argv>` in the repository root, threads pinned; return the JSON of its last stdout line.

    A worker killed by `timeout` or failing returns {"error": <one line>} rather than raising, so one bad cell
    leaves the rest of a table standing. With `inprocess` (the script's main), the worker runs in this process
    instead: for smoke tests, where start-up would cost more than the work (peak RSS is then this process's).
    """
    if inprocess is not None:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            inprocess(list(argv[1:]))
        return json.loads([ln for ln in buf.getvalue().splitlines() if ln.startswith("{")][-1])
    cmd = [sys.executable, *argv]
    env = {**os.environ, **THREAD_ENV, "PYTHONPATH": str(ROOT), "PYTHONWARNINGS": "ignore"}
    try:
        proc = subprocess.run(
            cmd, check=False, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return {"error": f"worker killed after {timeout:.0f} s"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"exit {proc.returncode}: {tail[:200]}"}
    return json.loads(lines[-1])


def emit(result: dict[str, Any]) -> None:
    """A worker's answer: one JSON line on stdout, with its peak RSS."""
    print(json.dumps({**result, "peak_rss_mb": round(peak_rss_mb(), 1)}), flush=True)


def spread(values: Iterable[float], fmt: str = ".2f") -> str:
    """ "median (min–max)" of the values in format `fmt` (e.g. ",.0f" for rates), or "–" for none."""
    v = [x for x in values if x is not None]
    if not v:
        return "–"
    if len(v) == 1:
        return format(v[0], fmt)
    return f"{format(statistics.median(v), fmt)} ({format(min(v), fmt)}–{format(max(v), fmt)})"


def median(values: Iterable[float]) -> float | None:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def command_line() -> str:
    """The exact command that produced this output, relative to the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(ROOT)
    except ValueError:
        pass
    return shlex.join(["python", str(script), *sys.argv[1:]])


def machine_line() -> str:
    """What the figures were measured on, for the header of each section."""
    import torch

    try:
        import stable_baselines3

        sb3 = f", stable-baselines3 {stable_baselines3.__version__}"
    except ImportError:
        sb3 = ""
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (load {load} at the start), "
        f"Python {platform.python_version()}, torch {torch.__version__}{sb3}; one torch thread per process"
    )


def write_section(name: str, body: str, path: Path | None = None) -> Path:
    """Replace (or append) the section `name` of the report, leaving the other scripts' sections as they are.

    Sections sit between `<!-- begin NAME -->` and `<!-- end NAME -->` so each script can be rerun alone.
    """
    path = path or REPORT
    path.parent.mkdir(parents=True, exist_ok=True)
    text = (
        path.read_text()
        if path.exists()
        else (
            "# Benchmarks\n\nWritten by the scripts in `benchmarks/` (see benchmarks/README.md); each "
            "section says the command that produced it. Rerun a script to replace its section.\n"
        )
    )
    block = f"<!-- begin {name} -->\n{body.rstrip()}\n<!-- end {name} -->"
    pattern = re.compile(rf"<!-- begin {re.escape(name)} -->.*?<!-- end {re.escape(name)} -->", re.DOTALL)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else f"{text.rstrip()}\n\n{block}\n"
    path.write_text(text)
    return path


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]], align: str | None = None) -> str:
    """A markdown table; `align` is one character per column, "l" or "r" (default: first left, rest right)."""
    align = align or "l" + "r" * (len(header) - 1)
    return markdown.table(header, rows, [" --- " if a == "l" else " ---: " for a in align])


_ABSENT = object()


class Profile:
    """Exclusive wall time per category, from timers wrapped around library methods.

    A timer nested in another (the env inside SB3's Monitor, backward inside an update) is taken out of its
    parent, so the categories add up to at most the wall time; the rest is `other`.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self._stack: list[list[float]] = []  # [start, time spent in children]
        self._patched: list[tuple[Any, str, Any]] = []  # (owner, attr, what was there before)
        self.paused = False

    def reset(self) -> None:
        self.totals = {}

    def patch(self, owner: Any, attr: str, new: Any) -> None:
        """Set `owner.attr = new`, remembering the old value for `restore`."""
        self._patched.append((owner, attr, vars(owner).get(attr, _ABSENT)))
        setattr(owner, attr, new)

    def restore(self) -> None:
        """Undo every patch and wrap, newest first (a method wrapped twice unwinds in order)."""
        while self._patched:
            owner, attr, old = self._patched.pop()
            if old is _ABSENT:
                delattr(owner, attr)  # it was inherited: uncover the parent's again
            else:
                setattr(owner, attr, old)

    def wrap(self, owner: Any, attr: str, category: str) -> bool:
        """Time every call of `owner.attr` under `category`; False when the attribute does not exist."""
        fn = getattr(owner, attr, None)
        if fn is None:
            return False
        prof = self

        def timed(*args, **kwargs):
            if prof.paused:
                return fn(*args, **kwargs)
            frame = [time.perf_counter(), 0.0]
            prof._stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                prof._stack.pop()
                elapsed = time.perf_counter() - frame[0]
                prof.totals[category] = prof.totals.get(category, 0.0) + elapsed - frame[1]
                if prof._stack:
                    prof._stack[-1][1] += elapsed

        timed.__wrapped__ = fn  # type: ignore[attr-defined]
        self.patch(owner, attr, timed)
        return True

    def shares(self, wall: float, categories: Sequence[str]) -> dict[str, float]:
        """Seconds per category over a window of `wall` seconds, `other` as the residual."""
        out = {c: round(self.totals.get(c, 0.0), 3) for c in categories}
        out["other"] = round(max(wall - sum(self.totals.values()), 0.0), 3)
        return out


def timed_call(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0
