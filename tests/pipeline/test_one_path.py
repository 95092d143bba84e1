"""One path for each thing: the atomic write, the new-goal step, the stages' command line, the public seams.

Where a mechanism exists once, a second copy is a place for the two to drift; these tests find the copies by
reading the source, and check the one mechanism by running it.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from envs.atomic import STAGING, staged

ROOT = Path(__file__).resolve().parents[2]
SOURCES = sorted(p for d in ("envs", "pipeline", "benchmarks") for p in (ROOT / d).rglob("*.py"))


def calls(path: Path, name: str) -> list[int]:
    """The lines of `path` that call `name` (e.g. "os.replace"), an attribute call or a bare one."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            dotted = f"{f.value.id}.{f.attr}" if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) \
                else getattr(f, "id", None)
            if dotted == name:
                lines.append(node.lineno)
    return lines


# --- one atomic write -------------------------------------------------------------------------------------------


def test_only_the_atomic_module_renames_files_into_place():
    renames = {str(p.relative_to(ROOT)): calls(p, "os.replace") for p in SOURCES}
    assert {p: lines for p, lines in renames.items() if lines} == {"envs/atomic.py": renames["envs/atomic.py"]}


def test_staged_replaces_on_success_and_leaves_the_folder_as_it_was_on_error(tmp_path):
    (tmp_path / "a.txt").write_text("old")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "old.png").write_text("old")
    with pytest.raises(RuntimeError), staged(tmp_path) as tmp:
        (tmp / "a.txt").write_text("half")
        raise RuntimeError("killed mid-write")
    assert (tmp_path / "a.txt").read_text() == "old" and not list(tmp_path.glob(f"{STAGING}*"))
    with staged(tmp_path) as tmp:
        (tmp / "a.txt").write_text("new")
        (tmp / "results").mkdir()
        (tmp / "results" / "new.png").write_text("new")
        assert (tmp_path / "a.txt").read_text() == "old"  # nothing is in place before the block ends
    assert (tmp_path / "a.txt").read_text() == "new"
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["new.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "results"]


def test_staged_moves_only_the_named_files(tmp_path):
    # an exporter's side files stay in the scratch folder, which goes
    with staged(tmp_path / "run", only=("policy.onnx",)) as tmp:
        (tmp / "policy.onnx").write_bytes(b"graph")
        (tmp / "policy.onnx.data").write_bytes(b"side")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["policy.onnx"]


# --- one new-goal step in the task core, one command line for the stages ------------------------------------------


def test_the_task_core_starts_a_goal_in_one_place():
    # d0, the distance when the current goal was spawned, is set where a goal starts: in one method
    source = (ROOT / "envs/nav_env.py").read_text()
    writes = re.findall(r"self\.d0(?:\[[^\]]*\] =|\.copy_\()", source)
    assert len(writes) == 1, writes


def test_every_stage_command_line_is_the_one_entry_helper():
    mains = [str(p.relative_to(ROOT)) for p in SOURCES if re.search(r"^@hydra\.main", p.read_text(), re.M)]
    assert mains == []
    stages = [p for p in SOURCES if 'if __name__ == "__main__":\n    stage_main(run)' in p.read_text()]
    assert len(stages) >= 7


# --- public seams ---------------------------------------------------------------------------------------------


def project_imports(path: Path) -> list[tuple[str, str]]:
    """(module, name) of every `from <project module> import <name>` in `path`, lazy ones included."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in (
                "envs", "pipeline", "benchmarks"):
            out += [(node.module, a.name) for a in node.names]
    return out


def test_no_module_imports_another_modules_private_name():
    private = [f"{p.relative_to(ROOT)}: from {m} import {n}" for p in SOURCES for m, n in project_imports(p)
               if n.startswith("_") and n != "__version__"]
    assert private == []


def test_cells_resolve_run_and_eval_dirs_by_the_path_rules_without_the_evaluate_stage():
    imported = {m for m, _ in project_imports(ROOT / "pipeline/cells.py")}
    assert "pipeline.evaluate" not in imported and "pipeline.paths" in imported


# --- text that says what the code does ------------------------------------------------------------------------


def test_ddpg_names_the_methods_it_has():
    from pipeline.algorithms.ddpg import DDPG

    first = (ROOT / "pipeline/algorithms/ddpg.py").read_text().splitlines()[0]
    named = re.search(r"style: (.*)\.$", first).group(1).split(" / ")
    assert named and all(callable(getattr(DDPG, name, None)) for name in named), named


def test_the_stage_logger_describes_no_learn_loop():
    # neither runner has rsl_rl's learn(): the logger's text must not say the stage calls it
    assert "learn()" not in (ROOT / "pipeline/runners/stage_logger.py").read_text()


def test_no_benchmark_patches_the_code_it_times():
    # a benchmark times the pipeline's own code paths (train.precision for bf16), never a patched copy of them
    patched = []
    for p in (ROOT / "benchmarks").glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Assign):
                for t in node.targets:
                    if isinstance(t, ast.Attribute) and (t.attr == "update" or isinstance(t.value, ast.Name)
                                                         and t.value.id in ("train_profile", "train", "evaluate")):
                        patched.append(f"{p.name}:{node.lineno}")
    assert patched == []


def test_train_vs_sb3_is_split_by_role():
    # the ours -> SB3 map, the clock, the orchestration and the tables are modules of their own; the script keeps
    # its command line and the worker (whose start-up it times from its first line)
    roles = {"sb3_hparams": set(), "solve_clock": set(), "sb3_runs": {"sb3_hparams"},
             "sb3_tables": {"sb3_hparams", "sb3_runs", "solve_clock"}}
    for name, allowed in roles.items():
        imported = {m.partition(".")[2] or n for m, n in project_imports(ROOT / f"benchmarks/{name}.py")
                    if m.split(".")[0] == "benchmarks"}
        assert imported - {"common"} <= allowed, (name, imported)
    assert len((ROOT / "benchmarks/train_vs_sb3.py").read_text().splitlines()) < 400
