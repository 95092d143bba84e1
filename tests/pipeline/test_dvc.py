"""The DVC pipeline end to end on a tiny preset, in a fresh git repo copied from this one.

`smoke_pipeline` (session-scoped; test_evaluate and test_mlflow_ui reuse it) copies the repository's files
into tmp, adds the preset `tiny` (the smoke preset, DDPG only, shapings none and lyapunov, one seed, 8
evaluation episodes) and runs `dvc exp run -S experiment=tiny`: every stage, with DVC's Hydra composition.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from dvc.utils.hydra import compose_and_dump

# one worker under pytest-xdist runs the session's DVC smoke pipeline for these three files (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("smoke_pipeline")

ROOT = Path(__file__).resolve().parents[2]
TINY_MATRIX = {"algo": ["ddpg"], "shaping": ["none", "lyapunov"], "seed": [0]}
# each cell's folder under runs/<experiment>/ and eval/<experiment>/: <algo>-<shaping>/s<seed>
CELLS = [f"ddpg-{s}/s0" for s in TINY_MATRIX["shaping"]]


def sh(repo: Path, *cmd: str, timeout: int = 300) -> subprocess.CompletedProcess:
    """Run a command in `repo` with this interpreter's folder first on PATH (stages call `python`)."""
    env = {
        **os.environ,
        "DVC_NO_ANALYTICS": "1",
        "PYTHONPATH": str(repo),
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "GIT_AUTHOR_NAME": "test",
        "GIT_AUTHOR_EMAIL": "test@example.com",
        "GIT_COMMITTER_NAME": "test",
        "GIT_COMMITTER_EMAIL": "test@example.com",
    }
    return subprocess.run(list(cmd), cwd=repo, env=env, capture_output=True, text=True, timeout=timeout)


def dvc(repo: Path, *args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return sh(repo, sys.executable, "-m", "dvc", *args, timeout=timeout)


def copy_repo(dest: Path) -> Path:
    """This repository's tracked and unignored files, as a fresh git repo with one commit (a clone)."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\0")
    for rel in filter(None, listed):
        if (ROOT / rel).is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)
    # the tiny preset: the smoke preset renamed, with a short evaluation and a two-cell matrix
    smoke = yaml.safe_load((dest / "conf/experiment/smoke.yaml").read_text())
    tiny = {**smoke, "experiment_name": "tiny", "evaluate": {"episodes": 8, "trajectories": 4},
            "report": {"matrix": TINY_MATRIX}}  # one file per experiment: its matrix in it
    (dest / "conf/experiment/tiny.yaml").write_text("# @package _global_\n" + yaml.safe_dump(tiny))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "clone"]):
        assert sh(dest, *cmd).returncode == 0
    return dest


def ran(proc: subprocess.CompletedProcess) -> list[str]:
    """The stages a dvc repro / exp run executed."""
    return [line.split("'")[1] for line in proc.stdout.splitlines() if line.startswith("Running stage")]


_RAN: dict[str, Path] = {}


def run_pipeline(tmp_path_factory) -> Path:
    """Once per test session: a repo copy in which `dvc exp run -S experiment=tiny` ran the whole pipeline."""
    # memoised here, not by the fixture: each module importing the fixture gets its own fixture cache
    if "repo" not in _RAN:
        repo = copy_repo(tmp_path_factory.mktemp("repo"))
        proc = dvc(repo, "exp", "run", "-S", "experiment=tiny", timeout=600)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        stages = ran(proc)
        assert stages[:2] == ["params", "build_world"] and stages[-1] == "report", stages
        # one train and one evaluate stage per variant (its seeds run in a process pool)
        cells = [f"{s}@ddpg-{v}" for s in ("train", "evaluate") for v in TINY_MATRIX["shaping"]]
        assert sorted(stages) == sorted(["params", "build_world", "report", *cells])
        _RAN["repo"] = repo
    return _RAN["repo"]


@pytest.fixture(scope="session")
def smoke_pipeline(tmp_path_factory) -> Path:
    """The repo copy the pipeline ran in (shared by test_evaluate and test_mlflow_ui)."""
    return run_pipeline(tmp_path_factory)


def test_exp_run_composes_params_and_writes_every_output(smoke_pipeline):
    repo = smoke_pipeline
    params = yaml.safe_load((repo / "params.yaml").read_text())
    assert params["experiment_name"] == "tiny" and params["report"]["matrix"] == TINY_MATRIX
    for cell in CELLS:
        assert (repo / "artifacts/runs/tiny" / cell / "policy.pt").is_file()
        assert (repo / "artifacts/eval/tiny" / cell / "eval.json").is_file()
    metrics = json.loads((repo / "reports/metrics.json").read_text())
    # per algorithm and measure: aggregates per variant, P(improvement) and its verdict per shaping
    assert sorted(metrics) == ["ddpg"] and sorted(metrics["ddpg"]) == ["origin", "random", "train"]
    success = metrics["ddpg"]["random"]["success_rate"]
    assert sorted(success["variants"]) == ["lyapunov", "none"]
    # one seed a side: no test can reject anything at 5%
    assert success["improvement"]["lyapunov"]["verdict"] == "inconclusive"
    assert success["improvement"]["lyapunov"]["family"] == "primary"
    assert "![all variants](results/reward_all.png)" in (repo / "reports/report.md").read_text()
    # DVC sees the metrics and the plot series
    shown = dvc(repo, "metrics", "show", "--json")
    assert shown.returncode == 0 and "success_rate" in shown.stdout
    # mlflow.db and the artifact store are shared state, never DVC outputs
    lock = (repo / "dvc.lock").read_text()
    assert "mlflow.db" not in lock and "mlruns" not in lock


def test_second_repro_is_a_no_op(smoke_pipeline):
    proc = dvc(smoke_pipeline, "repro")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ran(proc) == [] and "Data and pipelines are up to date" in proc.stdout


def test_changing_eta_touches_only_what_depends_on_it(smoke_pipeline, tmp_path):
    repo = tmp_path / "eta"
    shutil.copytree(smoke_pipeline, repo, symlinks=True)
    shaping = repo / "conf/shaping/lyapunov.yaml"
    shaping.write_text(shaping.read_text().replace("eta: 0.4", "eta: 0.3"))
    # a plain repro before recomposing: the params stage refuses the stale params.yaml in one sentence
    stale = dvc(repo, "repro", "params")
    assert stale.returncode != 0
    assert "params.yaml key shaping.eta = 0.4 is invalid" in stale.stdout + stale.stderr
    # recomposed as dvc exp run does, the check passes and writes the same token: only eta's dependants change
    compose_and_dump(repo / "params.yaml", str(repo / "conf"), None, "config", str(repo), ["experiment=tiny"])
    assert dvc(repo, "repro", "params").returncode == 0
    # the default pipeline only: reports/tuning/dvc.yaml's never-run tune stages always show as changed
    changed = set(json.loads(dvc(repo, "status", "dvc.yaml", "--json").stdout))
    assert changed == {"train@ddpg-lyapunov"}, changed


def test_matrix_value_naming_no_config_is_one_sentence(smoke_pipeline, tmp_path):
    # a preset's matrix that names a shaping with no conf/shaping/<name>.yaml
    repo = tmp_path / "badmatrix"
    shutil.copytree(smoke_pipeline, repo, symlinks=True, ignore=shutil.ignore_patterns("artifacts", "mlruns"))
    tiny = yaml.safe_load((repo / "conf/experiment/tiny.yaml").read_text())
    tiny["report"]["matrix"]["shaping"] = ["none", "lyapunovv"]
    (repo / "conf/experiment/tiny.yaml").write_text("# @package _global_\n" + yaml.safe_dump(tiny))
    before = (repo / "params.yaml").read_text()
    proc = sh(repo, sys.executable, "-m", "pipeline.params", "experiment=tiny")
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()[-1]
    assert err == (
        "error: report.matrix.shaping = 'lyapunovv' is invalid: must be one of lyapunov, lyapunov_value, "
        "none, potential."
    )
    assert (repo / "params.yaml").read_text() == before


def test_committed_params_yaml_is_the_composition_of_conf():
    from pipeline import params

    assert params.check(ROOT / "params.yaml")["choices"][0] == "experiment=paper"


def test_every_preset_is_named_after_its_file():
    # dvc.yaml hands stages experiment=${experiment_name}: a preset's name must be its file's
    for path in (ROOT / "conf/experiment").glob("*.yaml"):
        assert yaml.safe_load(path.read_text())["experiment_name"] == path.stem, path


# --- DVC deps follow the imports -------------------------------------------------------------------------------

PROJECT_PACKAGES = ("envs", "pipeline")
"""The project's importable packages (their modules are what a stage's deps must name)."""


def module_file(name: str) -> Path | None:
    """The project file of module `name` (a package's __init__.py), or None outside the project."""
    if name.split(".")[0] not in PROJECT_PACKAGES:
        return None
    base = ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(path: Path) -> set[str]:
    """Every module `path` imports, at its top or inside a function (a lazy import runs just the same)."""
    import ast

    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)  # `from pipeline import checkpoint`
    return names


def string_named_modules(stage_cmd: str, module: str) -> set[str]:
    """The project modules a module loads by name rather than by an import statement: the variant stage's
    `variant.stage` module, and the class_name strings of conf/algo/ that the train stage resolves."""
    names = set()
    if module == "pipeline.variant":
        from pipeline.variant import STAGES

        names.update(STAGES[s][0] for s in STAGES if f"variant.stage={s}" in stage_cmd)
    if module == "pipeline.train":
        for path in (ROOT / "conf/algo").glob("*.yaml"):
            for line in path.read_text().splitlines():
                if "class_name:" in line:
                    names.add(line.split("class_name:")[1].strip().split(":")[0])
    return names


def stage_files(cmd: str) -> set[Path]:
    """The project files `python -m <module> ...` runs: the module's transitive project imports, packages'
    __init__.py included (importing pipeline.train runs pipeline/__init__.py first)."""
    module = cmd.split("python -m ")[1].split()[0]
    todo, seen = [module], set()
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # a module's parent packages are imported first
            prefix = ".".join(parts[:i])
            path = module_file(prefix)
            if path is None or path in seen:
                continue
            seen.add(path)
            todo.extend(imported_modules(path) | string_named_modules(cmd, prefix))
        package_main = ROOT.joinpath(*parts, "__main__.py")
        if name == module and package_main.is_file() and package_main not in seen:  # python -m <package>
            seen.add(package_main)
            todo.extend(imported_modules(package_main))
    return seen


def dvc_stages() -> list:
    """pytest params: (dvc file, stage, its cmd, its deps, the folder deps are relative to) of every stage of every
    dvc.yaml, with the id <file>:<stage>."""
    out = []
    for dvc_file in (ROOT / "dvc.yaml", ROOT / "reports/tuning/dvc.yaml"):
        doc = yaml.safe_load(dvc_file.read_text())
        for name, stage in doc["stages"].items():
            wdir = (dvc_file.parent / stage.get("wdir", ".")).resolve()
            rel = str(dvc_file.relative_to(ROOT))
            out.append(pytest.param(rel, name, " ".join(stage["cmd"].split()), stage.get("deps", []), wdir,
                                    id=f"{rel}:{name}"))
    return out


@pytest.mark.parametrize("dvc_file, name, cmd, deps, wdir", dvc_stages())
def test_every_stage_depends_on_every_project_module_it_runs(dvc_file, name, cmd, deps, wdir):
    # a stage whose deps miss a module it imports keeps results that today's code would not produce
    covered = [(wdir / d).resolve() for d in deps if isinstance(d, str)]
    files = stage_files(cmd)
    missing = sorted(str(f.relative_to(ROOT)) for f in files if not any(f == c or f.is_relative_to(c) for c in covered))
    assert not missing, f"{dvc_file} stage {name} runs {missing} but its deps do not name them"
    # and no code dep it does not run: editing that file would rerun the stage (a training) for nothing
    code = [c for c in covered if c.is_relative_to(ROOT) and c.relative_to(ROOT).parts[0] in PROJECT_PACKAGES]
    unused = sorted(str(c.relative_to(ROOT)) for c in code if not any(f == c or f.is_relative_to(c) for f in files))
    assert not unused, f"{dvc_file} stage {name} depends on {unused}, which it does not run"


def test_the_import_walk_finds_lazy_and_string_named_modules():
    # the walk itself: train's run reaches the runners by conf's class_name and ddpg's NOISES by a lazy import
    files = {str(f.relative_to(ROOT)) for f in stage_files("python -m pipeline.variant variant.stage=train")}
    assert {"pipeline/variant.py", "pipeline/train.py", "pipeline/runners/on_policy.py",
            "pipeline/algorithms/ddpg.py", "pipeline/__init__.py", "envs/__init__.py"} <= files
    # python -m <package> runs its __main__.py
    assert ROOT / "pipeline/report/__main__.py" in stage_files("python -m pipeline.report experiment=paper")
