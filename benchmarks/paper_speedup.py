"""The paper reproduction against the paper's Gazebo setting: wall time vs simulated time at 5 Hz control.

    python benchmarks/paper_speedup.py --full-repro                           # the whole default pipeline, profiled
    python benchmarks/paper_speedup.py --full-repro --baseline a9204c9        # ... and against an older commit
    python benchmarks/paper_speedup.py --repro [--workdir .] [--targets ...]   # time `dvc repro --force`
    python benchmarks/paper_speedup.py [--runs-dir artifacts/runs/paper]      # read finished train runs
    python benchmarks/paper_speedup.py --train [--runs ppo:lyapunov ddpg:lyapunov] [--quick]

The paper trains in Gazebo in real time: one env step is one 0.2 s control step, so a run of E env steps is
E x 0.2 s of simulated time. The speed-up is that simulated time over our wall time.
- `--repro` runs the default `dvc repro --force` (dvc.yaml) in --workdir, stamps each "Running stage 'X':"
  line DVC prints, and so gets every stage's wall time (a stage ends where the next begins, DVC's caching of
  its outputs included). Each train stage's run dir comes from composing its command's Hydra overrides;
  its episodes.csv gives the env steps. Speed-up = total simulated time / total `dvc repro` wall time.
- Without `--repro`: every episodes.csv under --runs-dir (default artifacts/runs/paper, what the paper
  experiment writes) gives env steps and training wall time (its last row), per run.
- `--train` first trains the runs (the train stage's command, experiment=paper, seed 0) into a temporary
  folder, timing each process; `--quick` trains 100 episodes instead of 1000.
- `--baseline REV` (with --full-repro): in the same invocation, after the full pipeline, the same pipeline on a
  smaller matrix (--baseline-seeds seeds per variant) twice: from this work tree and from commit REV (`git archive`),
  each in its own fresh copy, so the ratio compares two codes on one matrix, one machine, minutes apart.
Every stage's peak RSS per process is the largest VmHWM (/proc) of the processes dvc ran for it (stage commands,
their workers), sampled every 0.5 s.
Writes the section "paper" of reports/benchmarks.md.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not an installed package
from benchmarks.common import (
    ROOT,
    THREAD_ENV,
    command_line,
    machine_line,
    markdown_table,
    pin_threads,
    write_section,
)

TARGET = 100.0  # the speed-up over simulated real time
STAGE_LINE = re.compile(r"^Running stage '(?P<name>[^']+)':")


def read_episodes(path: Path) -> dict:
    """Episodes, env steps and training wall time (its last row) of one episodes.csv."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {"episodes": 0, "env_steps": 0, "wall_s": 0.0}
    last = rows[-1]
    return {"episodes": len(rows), "env_steps": int(last["env_steps"]), "wall_s": float(last["wall_time"])}


def compose(overrides: list[str], workdir: Path):
    """The composed config of a stage command's overrides (resolving run_dir, control_dt)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(str(workdir / "conf"), version_base="1.3"):
        return hydra_compose("config", overrides=overrides)


def train_overrides(cmd: str) -> list[str] | None:
    """The Hydra overrides of a train stage's command (`pipeline.train`, or `pipeline.variant
    variant.stage=train`), or None for any other command."""
    words = shlex.split(cmd)
    module = next((m for m in ("pipeline.train", "pipeline.variant") if m in words), None)
    if module is None:
        return None
    rest = words[words.index(module) + 1 :]
    overrides = [w for w in rest if "=" in w and not w.startswith("-")]
    if module == "pipeline.variant" and "variant.stage=train" not in overrides:
        return None
    # a multirun (-m a=1,2) has no single run dir; overrides are key=value words
    return None if "-m" in rest or "--multirun" in rest else overrides


def stage_run_dirs(cmd: str, workdir: Path) -> tuple[list[Path], float]:
    """The run dirs a train stage's command writes (one per seed for pipeline.variant), and control_dt."""
    overrides = train_overrides(cmd)
    if overrides is None:
        return [], 0.0
    cfg = compose(overrides, workdir)
    seeds = list(cfg.report.matrix.seed) if "pipeline.variant" in cmd else [int(cfg.seed)]
    dirs = [workdir / compose([*overrides, f"seed={s}"], workdir).train.run_dir for s in seeds]
    return dirs, float(cfg.env.control_dt)


def dvc_env() -> dict[str, str]:
    """Stage commands call `python` and `dvc`: this interpreter's, one thread each, no analytics."""
    bin_dir = str(Path(sys.executable).parent)
    return {
        **os.environ,
        **THREAD_ENV,
        "DVC_NO_ANALYTICS": "1",
        "PATH": f"{bin_dir}:{os.environ.get('PATH', '')}",
    }


def copy_work_tree(src: Path, dst: Path) -> Path:
    """Copy the files git sees (tracked and untracked, not ignored) to `dst`, a DVC project without git.

    `dvc repro --force` rewrites stage outputs, dvc.lock and the MLflow store; in a copy it leaves the work
    tree that others are editing alone.
    """
    files = (
        subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=src,
            check=True,
            capture_output=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for rel in filter(None, files):
        if (src / rel).is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src / rel, dst / rel)
    return without_git(dst)


def without_git(dst: Path) -> Path:
    """Make the copy of a project at `dst` a DVC project that does not look for git (its copy has none)."""
    (dst / ".dvc").mkdir(exist_ok=True)
    (dst / ".dvc" / "config.local").write_text("[core]\n    no_scm = true\n")
    return dst


def descendants(root: int) -> list[int]:
    """Every live process below `root` (children, their children, ...), from /proc's parent links."""
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                stat = Path(entry.path, "stat").read_text()
            except OSError:  # ended while we looked
                continue
            # the command name (field 2) is in parentheses and may hold spaces: the parent pid follows its ")"
            ppid = int(stat.rpartition(")")[2].split()[1])
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [root]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def peak_rss_kb(pid: int) -> int:
    """A process's peak resident set size so far (VmHWM), 0 where it has ended or is not readable."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


class RssSampler(threading.Thread):
    """Every 0.5 s, the largest VmHWM among `root`'s descendants, credited to the stage running then."""

    def __init__(self, root: int, stages: list[dict]) -> None:
        super().__init__(daemon=True)
        self.root, self.stages, self.done = root, stages, threading.Event()

    def run(self) -> None:
        while not self.done.wait(0.5):
            if not self.stages:
                continue
            stage = self.stages[-1]
            peak = max((peak_rss_kb(p) for p in descendants(self.root)), default=0)
            stage["peak_rss_mb"] = max(stage.get("peak_rss_mb", 0.0), peak / 1024)


def repro(workdir: Path, targets: list[str]) -> tuple[list[dict], float]:
    """Run `dvc repro --force [targets]`: each stage's name, command, wall time and peak RSS per process, and
    the total."""
    cmd = ["dvc", "repro", "--force", *targets]
    stages: list[dict] = []
    t0 = time.perf_counter()
    # stderr (progress bars, warnings) to a file outside the work tree, for the error message
    with (
        tempfile.NamedTemporaryFile("w", prefix="dvc-repro-", suffix=".log", delete=False) as log,
        subprocess.Popen(
            cmd, cwd=workdir, env=dvc_env(), stdout=subprocess.PIPE, stderr=log, text=True
        ) as proc,
    ):
        sampler = RssSampler(proc.pid, stages)
        sampler.start()
        for line in proc.stdout:
            now = time.perf_counter() - t0
            m = STAGE_LINE.match(line)
            if m:
                if stages:
                    stages[-1]["wall_s"] = now - stages[-1]["start_s"]
                stages.append({"name": m["name"], "start_s": now, "cmd": ""})
            elif line.startswith("> ") and stages:
                stages[-1]["cmd"] += line[2:].strip() + " "
        sampler.done.set()
        sampler.join()
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(
            f"error: `{shlex.join(cmd)}` exited with {proc.returncode} in {workdir} "
            f"(its stderr is in {log.name})."
        )
    if stages:
        stages[-1]["wall_s"] = total - stages[-1]["start_s"]
    return stages, total


def pipeline_stages(workdir: Path) -> list[str]:
    """Every stage name of the default pipeline (matrix cells expanded), e.g. train@ppo-none."""
    out = subprocess.run(
        ["dvc", "stage", "list", "--name-only"],
        cwd=workdir,
        env=dvc_env(),
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return out.split()


def stage_kind(name: str) -> str:
    """train@ppo-none -> "train@ppo" (a cell's cost depends on its algo); build_world -> build_world."""
    stage, _, cell = name.partition("@")
    return f"{stage}@{cell.split('-')[0]}" if cell else stage


def train_runs(runs: list[str], episodes: int, out: Path) -> list[dict]:
    """Train each algo:shaping by the train stage's command (experiment=paper, seed 0), timing each."""
    results = []
    for spec in runs:
        algo, _, shaping = spec.partition(":")
        overrides = [
            "experiment=paper",
            f"algo={algo}",
            f"shaping={shaping or 'lyapunov'}",
            "seed=0",
            f"train.episodes={episodes}",
            "train.progress=false",
            f"artifacts_dir={out}",
            f"tracking.uri=sqlite:///{out}/mlflow.db",
        ]
        cmd = [sys.executable, "-m", "pipeline.train", *overrides]
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, env={**os.environ, **THREAD_ENV}, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        cfg = compose(overrides, ROOT)
        results.append(
            {
                "run": f"{algo}-{shaping or 'lyapunov'}-s0",
                "process_s": wall,
                "dt": float(cfg.env.control_dt),
                **read_episodes(Path(cfg.train.run_dir) / "episodes.csv"),
            }
        )
        print(
            f"  trained {spec}: {results[-1]['episodes']} episodes, {results[-1]['env_steps']:,} env steps, "
            f"{wall:.0f} s",
            file=sys.stderr,
        )
    return results


def speed(sim_s: float, wall_s: float) -> str:
    return f"{sim_s / wall_s:,.0f}×" if wall_s > 0 else "–"


def verdict(sim_s: float, wall_s: float) -> str:
    return "met" if wall_s > 0 and sim_s / wall_s >= TARGET else "missed"


def runs_table(results: list[dict], source: str) -> str:
    rows = []
    for r in results:
        sim = r["env_steps"] * r["dt"]
        wall = r.get("process_s", r["wall_s"])
        rows.append(
            [
                r["run"],
                r["episodes"],
                f"{r['env_steps']:,}",
                f"{sim / 3600:.1f}",
                f"{r['wall_s']:.0f}",
                f"{r['process_s']:.0f}" if "process_s" in r else "–",
                speed(sim, wall),
                verdict(sim, wall),
            ]
        )
    sim_total = sum(r["env_steps"] * r["dt"] for r in results)
    wall_total = sum(r.get("process_s", r["wall_s"]) for r in results)
    rows.append(
        [
            "**all runs**",
            sum(r["episodes"] for r in results),
            f"{sum(r['env_steps'] for r in results):,}",
            f"{sim_total / 3600:.1f}",
            f"{sum(r['wall_s'] for r in results):.0f}",
            f"{wall_total:.0f}" if all("process_s" in r for r in results) else "–",
            speed(sim_total, wall_total),
            verdict(sim_total, wall_total),
        ]
    )
    return "\n".join(
        [
            (
                f"Source: {source}. Simulated time = env steps × control_dt (0.2 s, the paper's 5 Hz). "
                "Speed-up = simulated time / wall time (the whole process where it was timed, else the "
                f"training loop from episodes.csv). Target ≥ {TARGET:g}×."
            ),
            "",
            markdown_table(
                [
                    "run",
                    "episodes",
                    "env steps",
                    "simulated h",
                    "training wall s (episodes.csv)",
                    "process wall s",
                    "speed-up",
                    "target",
                ],
                rows,
            ),
        ]
    )


def repro_table(stages: list[dict], total: float, workdir: Path, all_stages: list[str], where: str) -> str:
    rows, sim_total = [], 0.0
    sims: dict[str, float] = {}
    for s in stages:
        dirs, dt = stage_run_dirs(s["cmd"], workdir) if s["cmd"] else ([], 0.0)
        steps = sim = None
        found = [read_episodes(d / "episodes.csv") for d in dirs if (d / "episodes.csv").exists()]
        if found:
            steps = sum(r["env_steps"] for r in found)
            sim = steps * dt
            sim_total += sim
            sims[s["name"]] = sim
            # the cells' training loops (episodes.csv) against the stage's wall time: how busy the cores were
            s["cells"], s["loop_s"], s["env_steps"] = len(found), sum(r["wall_s"] for r in found), steps
        rows.append(
            [
                s["name"],
                f"{s['wall_s']:.1f}",
                f"{steps:,}" if steps is not None else "–",
                f"{sim / 3600:.1f}" if sim is not None else "–",
                speed(sim, s["wall_s"]) if sim else "–",
                f"{s['peak_rss_mb']:,.0f}" if s.get("peak_rss_mb") else "–",
            ]
        )
    # DVC's own time before the first stage (reading dvc.yaml, checking the cache)
    rows.append(
        ["(dvc before the first stage)", f"{stages[0]['start_s'] if stages else total:.1f}", "", "", "", ""]
    )
    label = "**dvc repro --force**" if len(stages) == len(all_stages) else f"**these {len(stages)} stages**"
    rows.append(
        [
            label,
            f"{total:.1f}",
            "",
            f"{sim_total / 3600:.1f}",
            speed(sim_total, total),
            f"{max(st.get('peak_rss_mb', 0.0) for st in stages):,.0f}" if stages else "–",
        ]
    )
    text = [
        (
            f"`dvc repro --force` in {where}, stage by stage (a stage's wall time runs from its "
            '"Running stage" line to the next; train stages\' env steps from their episodes.csv). '
            f"Simulated time = env steps × control_dt. Speed-up {speed(sim_total, total)} "
            f"(target ≥ {TARGET:g}×: {verdict(sim_total, total)})."
        ),
        "",
        markdown_table(["stage", "wall s", "env steps", "simulated h", "speed-up", "peak RSS MB per process"], rows),
    ]
    ran = {s["name"] for s in stages}
    missing = [n for n in all_stages if n not in ran]
    if missing:
        # the stages not run, each priced at the mean of the measured stages of its kind (same algo)
        walls: dict[str, list[float]] = {}
        simk: dict[str, list[float]] = {}
        for s in stages:
            walls.setdefault(stage_kind(s["name"]), []).append(s["wall_s"])
            if s["name"] in sims:
                simk.setdefault(stage_kind(s["name"]), []).append(sims[s["name"]])
        unpriced = sorted({stage_kind(n) for n in missing if stage_kind(n) not in walls})
        wall_all, sim_all = total, sim_total
        for n in missing:
            k = stage_kind(n)
            wall_all += sum(walls.get(k, [0.0])) / len(walls.get(k, [1]))
            sim_all += sum(simk.get(k, [0.0])) / len(simk.get(k, [1]))
        head = f"The default `dvc repro` has {len(all_stages)} stages; {len(missing)} were not run here."
        if [k for k in unpriced if k != "report"]:
            text += ["", f"{head} Not estimated: no stage of kind {', '.join(unpriced)} was measured."]
        else:
            text += [
                "",
                f"{head} Priced at the mean of the measured stages of their kind (same stage, same "
                f"algo), the whole pipeline would take ≈ {wall_all / 60:.0f} min for {sim_all / 3600:.0f} h "
                f"of simulated time: ≈ {speed(sim_all, wall_all)} (an estimate"
                + ("; the report stage not priced" if unpriced else "")
                + "). `python benchmarks/paper_speedup.py --repro` with no --targets measures it.",
            ]
    return "\n".join(text)


BUDGET_S = 15 * 60  # the goal for the default `dvc repro`


def time_profile(stages: list[dict], total: float, seeds: int, cores: int) -> str:
    """Where the wall time of a whole `dvc repro` went, by stage kind, and how many seeds fit in 15 min."""
    kinds: dict[str, dict] = {}
    for st in stages:
        kind = st["name"].partition("@")[0]
        k = kinds.setdefault(kind, {"wall": 0.0, "stages": 0, "cells": 0, "loop": 0.0, "rss": 0.0})
        k["rss"] = max(k["rss"], st.get("peak_rss_mb", 0.0))
        k["wall"] += st["wall_s"]
        k["stages"] += 1
        k["cells"] += st.get("cells", 0)
        k["loop"] += st.get("loop_s", 0.0)
    before = stages[0]["start_s"] if stages else total
    rows = [["(dvc before the first stage)", "", f"{before:.1f}", f"{before / total:.0%}", "", ""]]
    for kind, k in kinds.items():
        busy = f"{k['loop'] / k['wall']:.2f} of {cores}" if k["loop"] else ""
        rss = f"{k['rss']:,.0f}" if k["rss"] else "–"
        rows.append([kind, k["stages"], f"{k['wall']:.1f}", f"{k['wall'] / total:.0%}", busy, rss])
    rows.append(["**total**", len(stages), f"{total:.1f}", "100%", "", ""])
    per_seed = sum(kinds.get(k, {"wall": 0.0})["wall"] for k in ("train", "evaluate")) / max(seeds, 1)
    fixed = total - per_seed * seeds
    fit = int((BUDGET_S - fixed) // per_seed) if per_seed > 0 else 0
    lines = [
        "",
        f"Where the time goes ({seeds} seeds per variant, {cores} cores; \"cores busy\" = the cells' "
        "training loops (episodes.csv) over the stage's wall time — the rest is process start-up, imports, "
        "export, MLflow and the tail where one worker waits for the other):",
        "",
        markdown_table(["stage kind", "stages", "wall s", "share", "cores busy in training loops",
                        "peak RSS MB per process"], rows),
        "",
        f"Whole default pipeline: **{total / 60:.1f} min** wall (goal ≤ 15 min: "
        f"{'met' if total <= BUDGET_S else 'missed'}). Train + evaluate cost {per_seed:.0f} s of wall time per "
        f"seed (all variants); the rest ({fixed:.0f} s) does not grow with seeds. At that rate "
        f"**{fit} seeds** per variant fit in 15 min. Seeds per minute (per variant, trained and evaluated): "
        f"{seeds_per_minute(seeds, total):.2f} over the whole run, {60 / per_seed:.2f} at the margin.",
    ]
    return "\n".join(lines)


def measure_floors(algos: list[str]) -> dict[str, dict]:
    """Each algorithm's arithmetic floor per env step on this core (benchmarks/train_profile.py's `floor`: one
    iteration of the default config's trainer, its matrix products replayed alone), measured in this process."""
    from benchmarks import train_profile

    pin_threads(1)  # as the stage commands run: one thread per process
    out = {}
    for algo in algos:
        trainer, _, log = train_profile.warmed(algo, 16, [])
        out[algo] = train_profile.floor(trainer, log)
    return out


def train_by_algo(stages: list[dict]) -> dict[str, dict]:
    """The train stages that counted env steps, summed per algorithm (stage_kind's train@<algo>): steps and wall s."""
    per: dict[str, dict] = {}
    for st in stages:
        stage, _, algo = stage_kind(st["name"]).partition("@")
        if stage == "train" and st.get("env_steps"):
            a = per.setdefault(algo, {"steps": 0, "wall": 0.0})
            a["steps"] += st["env_steps"]
            a["wall"] += st["wall_s"]
    return per


def floor_table(stages: list[dict], total: float, cores: int, floors: dict[str, dict]) -> str:
    """Per algorithm, the train stages' env steps priced at the floor (on `cores` cores at once, as the stages run
    their cells) against their measured wall time; then the whole pipeline's wall time over the trainings' floor."""
    per = train_by_algo(stages)
    rows, floor_all = [], 0.0
    for algo, a in per.items():
        f = floors[algo]
        floor_s = a["steps"] * f["floor_us"] * 1e-6 / cores
        floor_all += floor_s
        rows.append([algo, f"{a['steps']:,}", f"{f['mflop_per_step']:.2f}", f"{f['gflops']:.1f}", f"{f['floor_us']:.0f}",
                     f"{floor_s / 60:.1f}", f"{a['wall'] / 60:.1f}", f"{a['wall'] / floor_s:.2f}"])
    rows.append(["**whole pipeline**", f"{sum(a['steps'] for a in per.values()):,}", "", "", "", f"{floor_all / 60:.1f}",
                 f"{total / 60:.1f}", f"{total / floor_all:.2f}" if floor_all else "–"])
    return "\n".join([
        "",
        "The floor (benchmarks/floor.py, measured in this invocation): each algorithm's matrix products per env step "
        "(forward while acting, the update's forward and backward, targets), as one iteration of its default trainer "
        f"ran them, replayed alone on this core at their own shapes; its minutes are the matrix's env steps at that "
        f"floor on {cores} cores. Measured: the train stages' wall time (the whole pipeline's in the last row).",
        "",
        markdown_table(["algo", "env steps", "MFLOP / env step", "matmul GFLOP/s at its shapes", "floor µs / env step",
                        "floor min", "measured min", "measured ÷ floor"], rows),
    ])


def seeds_per_minute(seeds: int, total_s: float) -> float:
    """Seeds per variant that a whole `dvc repro` of `total_s` trained and evaluated, per minute."""
    return seeds / (total_s / 60) if total_s > 0 else 0.0


SEED_LINE = re.compile(r"^(  seed: )\[[0-9, ]*\]", re.M)
"""conf/report/default.yaml's report.matrix.seed, the default matrix's seeds (the same line at a9204c9)."""


def small_matrix(workdir: Path, seeds: int) -> None:
    """Narrow a copy's default matrix to seeds 0..seeds-1 and recompose its params.yaml (as its README says to
    after editing conf/)."""
    path = workdir / "conf" / "report" / "default.yaml"
    text, n = SEED_LINE.subn(lambda m: m[1] + str(list(range(seeds))), path.read_text(), count=1)
    if n != 1:
        raise SystemExit(f"error: {path} has no `  seed: [...]` line (report.matrix.seed) to narrow to {seeds} seeds.")
    path.write_text(text)
    subprocess.run([sys.executable, "-m", "pipeline.params"], cwd=workdir, env=dvc_env(), check=True,
                   capture_output=True)


def export_commit(rev: str, dst: Path) -> Path:
    """Commit `rev`'s files (git archive) in `dst`, a DVC project without git as copy_work_tree makes one. Its
    stage commands import its own code: `python -m` puts the working directory first on sys.path."""
    archive = subprocess.run(["git", "archive", "--format=tar", rev], cwd=ROOT, check=True, capture_output=True)
    dst.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(dst, filter="data")
    return without_git(dst)


def kind_walls(stages: list[dict], total: float) -> dict[str, float]:
    """Wall seconds per stage kind (train, evaluate, report, the rest), and the total."""
    walls = {"train": 0.0, "evaluate": 0.0, "report": 0.0, "the rest (dvc, params, build_world)": 0.0}
    for st in stages:
        kind = st["name"].partition("@")[0]
        walls[kind if kind in walls else "the rest (dvc, params, build_world)"] += st["wall_s"]
    walls["the rest (dvc, params, build_world)"] += stages[0]["start_s"] if stages else total
    walls["**dvc repro --force**"] = total
    return walls


def baseline_table(rev: str, seeds: int, ours: tuple[list[dict], float], theirs: tuple[list[dict], float]) -> str:
    """The same small matrix, this work tree against commit `rev`: wall time per stage kind and the ratio."""
    mine, old = kind_walls(*ours), kind_walls(*theirs)
    rows = [[k, f"{old[k]:.1f}", f"{mine[k]:.1f}", f"{old[k] / mine[k]:.2f}×" if mine[k] > 0 else "–"] for k in mine]
    rss = [max((st.get("peak_rss_mb", 0.0) for st in side[0]), default=0.0) for side in (theirs, ours)]
    rows.append(["peak RSS MB per process", f"{rss[0]:,.0f}", f"{rss[1]:,.0f}", ""])
    spm = [seeds_per_minute(seeds, side[1]) for side in (theirs, ours)]
    rows.append(["seeds per minute", f"{spm[0]:.2f}", f"{spm[1]:.2f}", f"{spm[1] / spm[0]:.2f}×" if spm[0] else "–"])
    return "\n".join([
        f"Against commit {rev}, in the same invocation: the default pipeline on a smaller matrix ({seeds} seeds per "
        "variant, conf/report/default.yaml narrowed and params.yaml recomposed in each copy), this work tree and "
        f"`git archive {rev}`, each `dvc repro --force` in its own fresh copy, one after the other:",
        "",
        markdown_table(["stage kind", f"{rev}: wall s", "this tree: wall s", f"{rev} / this tree"], rows),
    ])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--repro", action="store_true", help="time `dvc repro --force` stage by stage (needs dvc.yaml)"
    )
    ap.add_argument(
        "--full-repro",
        action="store_true",
        help="the whole default pipeline (every stage) in a fresh copy of the work tree, with where the time goes",
    )
    ap.add_argument(
        "--keep",
        type=Path,
        help="with --full-repro: run in this new folder (a fresh copy of the work tree) and keep it, outputs "
        "and MLflow store included",
    )
    ap.add_argument(
        "--baseline",
        metavar="REV",
        help="with --full-repro: then the same pipeline on --baseline-seeds seeds, from this tree and from commit REV",
    )
    ap.add_argument("--baseline-seeds", type=int, default=2, help="seeds per variant of the --baseline comparison")
    ap.add_argument("--workdir", type=Path, default=ROOT, help="the project whose pipeline to run")
    ap.add_argument(
        "--in-place",
        action="store_true",
        help="run dvc repro in --workdir itself (default: in a temporary copy of its work tree)",
    )
    ap.add_argument(
        "--targets",
        nargs="*",
        default=[],
        help="dvc repro targets, e.g. evaluate@ppo-lyapunov (default: the whole pipeline)",
    )
    ap.add_argument("--runs-dir", type=Path, default=ROOT / "artifacts" / "runs" / "paper")
    ap.add_argument("--train", action="store_true", help="train the runs first (into a temporary folder)")
    ap.add_argument(
        "--runs", nargs="+", default=["ppo:lyapunov", "ddpg:lyapunov"], help="algo:shaping to train"
    )
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per trained run (paper: 1000)")
    ap.add_argument("--quick", action="store_true", help="--train with 100 episodes per run")
    ap.add_argument("--no-write", action="store_true", help="print only; leave the report alone")
    ap.add_argument("--report", type=Path, help="markdown file to write (default reports/benchmarks.md)")
    a = ap.parse_args(argv)
    if a.quick:
        a.episodes = min(a.episodes, 100)
    if a.full_repro:
        a.repro, a.targets, a.in_place = True, [], False
    if a.baseline is not None:
        known = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{a.baseline}^{{commit}}"], cwd=ROOT,
                               capture_output=True, text=True)
        if not a.full_repro or known.returncode != 0 or a.baseline_seeds < 1:
            raise SystemExit(f"error: --baseline is {a.baseline!r} with --baseline-seeds {a.baseline_seeds}; allowed: "
                             "a commit of this repository, with --full-repro, and at least 1 seed.")

    head = [
        "## 3. The paper reproduction vs the paper's Gazebo setting (simulated real time at 5 Hz)",
        "",
        f"Command: `{command_line()}`  ",
        f"Machine: {machine_line()}.",
        "",
    ]
    if a.repro:
        workdir = a.workdir.resolve()
        if not (workdir / "dvc.yaml").exists():
            raise SystemExit(
                f"error: --workdir is {workdir}, which has no dvc.yaml; allowed: a folder with the "
                "pipeline's dvc.yaml (or leave out --repro to read finished train runs)."
            )
        if a.keep is not None and (a.keep.exists() and any(a.keep.iterdir())):
            raise SystemExit(f"error: --keep is {a.keep}, which is not empty; allowed: a new or empty folder.")
        with tempfile.TemporaryDirectory(prefix="bench-repro-") as tmp:
            scratch = a.keep.resolve() if a.keep is not None else Path(tmp)
            # with --baseline the two smaller runs get copies of their own beside this one's
            full = scratch / "full" if a.baseline is not None else scratch
            where = workdir if a.in_place else copy_work_tree(workdir, full)
            all_stages = pipeline_stages(where)
            stages, total = repro(where, a.targets)
            label = str(workdir) if a.in_place else f"a temporary copy of {workdir}'s work tree"
            body = repro_table(stages, total, where, all_stages, label)
            if a.full_repro:
                seeds = len(compose([], where).report.matrix.seed)
                body += "\n" + time_profile(stages, total, seeds, os.cpu_count() or 1)
                floors = measure_floors(sorted(train_by_algo(stages)))
                body += "\n" + floor_table(stages, total, os.cpu_count() or 1, floors)
            if a.baseline is not None:
                # the full run's figures first, so that a failure in the comparison does not lose them
                print("\n".join([*head, body]), flush=True)
                if not a.no_write:
                    write_section("paper", "\n".join([*head, body]), a.report)
                k = a.baseline_seeds
                ours = copy_work_tree(workdir, scratch / "small-this-tree")
                small_matrix(ours, k)
                mine = repro(ours, [])
                theirs = export_commit(a.baseline, scratch / f"small-{a.baseline}")
                small_matrix(theirs, k)
                body += "\n\n" + baseline_table(a.baseline, k, mine, repro(theirs, []))
    elif a.train:
        with tempfile.TemporaryDirectory(prefix="bench-paper-") as tmp:
            results = train_runs(a.runs, a.episodes, Path(tmp))
        body = runs_table(
            results,
            f"fresh `python -m pipeline.train experiment=paper train.episodes={a.episodes} "
            "algo=... shaping=... seed=0` processes, timed whole (start-up and export included)",
        )
    else:
        # runs/<experiment>/<algo>-<shaping>/s<seed>/episodes.csv (and older flat <algo>-<shaping>-s<seed>/)
        files = sorted(a.runs_dir.rglob("episodes.csv"))
        if not files:
            raise SystemExit(
                f"error: --runs-dir is {a.runs_dir}, which holds no episodes.csv; allowed: a folder "
                "of finished train runs (or pass --train to train them, --repro to run dvc)."
            )
        results = []
        for f in files:
            cfg_file = f.parent / "config.yaml"
            dt = 0.2
            if cfg_file.exists():
                from omegaconf import OmegaConf

                dt = float(OmegaConf.load(cfg_file).env.control_dt)
            name = f.parent.relative_to(a.runs_dir).as_posix().replace("/", "-")
            results.append({"run": name, "dt": dt, **read_episodes(f)})
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(max(f.stat().st_mtime for f in files)))
        body = runs_table(
            results, f"{len(files)} finished runs' episodes.csv in {a.runs_dir} (newest {when})"
        )
    if not (ROOT / "dvc.yaml").exists() and not a.repro:
        body += (
            "\n\nThere is no dvc.yaml yet: once it exists, `python benchmarks/paper_speedup.py --repro` "
            "times the default `dvc repro --force` stage by stage."
        )
    text = "\n".join([*head, body])
    print(text)
    if not a.no_write:
        write_section("paper", text, a.report)


if __name__ == "__main__":
    main()
