"""The benchmark scripts run end to end on tiny budgets and write their report sections (no timings)."""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # benchmarks/ is not an installed package

from benchmarks import common, env_vs_gym, paper_speedup, sb3_hparams, train_vs_sb3

needs_sb3 = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None,
    reason="stable-baselines3 (the bench extra) is not installed",
)


def section(report: Path, name: str) -> str:
    text = report.read_text()
    begin, end = f"<!-- begin {name} -->", f"<!-- end {name} -->"
    assert begin in text and end in text, f"section {name} missing from {report}"
    return text[text.index(begin) : text.index(end)]


def table_rows(text: str, first_header: str) -> list[list[str]]:
    """Body rows of the markdown table whose header starts with `| first_header |`."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {first_header} |"))
    rows = []
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def test_write_section_replaces_only_its_own(tmp_path):
    report = tmp_path / "b.md"
    common.write_section("a", "first A", report)
    common.write_section("b", "first B", report)
    common.write_section("a", "second A", report)
    text = report.read_text()
    assert "second A" in text and "first B" in text and "first A" not in text
    assert text.index("second A") < text.index("first B")


def test_env_throughput_worker_subprocess(tmp_path):
    # the real path: one cell in its own process, its JSON line read back
    report = tmp_path / "b.md"
    cmd = [
        sys.executable,
        str(ROOT / "benchmarks" / "env_vs_gym.py"),
        "--sizes",
        "2",
        "--seconds",
        "0.05",
        "--repeats",
        "1",
        "--engines",
        "ours batched",
        "--report",
        str(report),
    ]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=120)
    rows = table_rows(section(report, "env"), "N")
    assert rows[0][0] == "2" and float(rows[0][1].replace(",", "")) > 0
    assert rows[0][3] == "not run"


@needs_sb3
def test_env_vs_gym_all_engines(tmp_path):
    report = tmp_path / "b.md"
    env_vs_gym.main(
        ["--sizes", "1", "2", "--seconds", "0.02", "--repeats", "1", "--inprocess", "--report", str(report)]
    )
    text = section(report, "env")
    assert "Command: `python" in text and "| SB3 adapter (batched) steps/s |" in text
    rates = table_rows(text, "N")
    assert [r[0] for r in rates] == ["1", "2"]
    for row in rates:
        assert all(float(c.replace(",", "")) > 0 for c in row[1:5])  # four engines' steps/s
        assert row[5].replace(".", "").isdigit()  # one repeat: the ratio alone


@needs_sb3
def test_train_vs_sb3_tiny(tmp_path):
    report, raw = tmp_path / "b.md", tmp_path / "raw.json"
    train_vs_sb3.main(
        [
            "--override",
            "experiment=smoke",
            "--algos",
            "all",
            "--num-envs",
            "2",
            "--repeats",
            "1",
            "--solve-repeats",
            "1",
            "--steps",
            "128",
            "--cap",
            "2",
            "--eval-every",
            "64",
            "--eval-episodes",
            "4",
            "--inprocess",
            "--report",
            str(report),
            "--json",
            str(raw),
        ]
    )
    text = section(report, "train")
    for heading in ("### Throughput", "### Time to 80%", "Where the time goes"):
        assert heading in text
    algos = [s.label for s in train_vs_sb3.ALGOS.values()]  # every row of the table: PPO, DDPG, TD3, SAC
    hp = table_rows(text, "algo")
    assert {r[0] for r in hp} == {*algos, "both"}
    throughput = table_rows(text[text.index("### Throughput") :], "algo")
    assert [r[0] for r in throughput] == algos
    assert all(r[6] in ("met", "missed") for r in throughput), throughput
    profile = table_rows(text, "run")
    assert [r[0] for r in profile] == [f"{x} {side}" for x in algos for side in ("ours", "SB3")]
    solve = table_rows(text[text.index("### Time to") :], "algo")
    assert len(solve) == len(algos) and all(
        ("s (" in c) or c.startswith("not reached in") for r in solve for c in r[2:4]
    )
    # SB3's side is profiled at its VecEnv adapter: every timer found its method
    runs = [r for phase in json.loads(raw.read_text()).values() for ps in phase.values() for p in ps for r in p]
    assert all(r["not_instrumented"] == [] for r in runs if r["side"] == "sb3"), runs


def test_paper_speedup_from_runs_hand_computed(tmp_path):
    # 10,000 env steps x 0.2 s = 2,000 s simulated in 20 s of training: 100x
    run = tmp_path / "runs" / "ppo-lyapunov-s0"
    run.mkdir(parents=True)
    with open(run / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["episode", "env_steps", "return", "length", "goals", "collision", "wall_time"])
        w.writerows([[0, 4000, 1.0, 250, 1, 0, 9.0], [1, 10000, 2.0, 375, 2, 0, 20.0]])
    report = tmp_path / "b.md"
    paper_speedup.main(["--runs-dir", str(tmp_path / "runs"), "--report", str(report)])
    rows = table_rows(section(report, "paper"), "run")
    assert rows[0][:3] == ["ppo-lyapunov-s0", "2", "10,000"]
    assert rows[0][6] == "100×" and rows[0][7] == "met"
    assert rows[-1][0] == "**all runs**"


@pytest.mark.skipif(shutil.which("git") is None, reason="dvc init needs git here")
def test_paper_speedup_times_dvc_stages(tmp_path):
    # a two-stage toy pipeline: stage names and walls from DVC's "Running stage" lines
    # stage b holds 200 MiB for 1.5 s: the sampler (every 0.5 s) sees its peak RSS, and credits it to b only
    hold = f"{sys.executable} -c \"import time; b = b'x' * (200 * 2**20); time.sleep(1.5)\""
    (tmp_path / "dvc.yaml").write_text(
        "stages:\n  a:\n    cmd: sleep 0.3 && echo a > a.txt\n    outs: [a.txt]\n"
        f"  b:\n    cmd: cat a.txt > b.txt && {hold}\n    deps: [a.txt]\n    outs: [b.txt]\n"
    )
    dvc = str(Path(sys.executable).with_name("dvc"))
    subprocess.run([dvc, "init", "--no-scm", "-q"], cwd=tmp_path, check=True, timeout=60)
    stages, total = paper_speedup.repro(tmp_path, [])
    assert [s["name"] for s in stages] == ["a", "b"]
    assert stages[0]["wall_s"] >= 0.3 and total >= sum(s["wall_s"] for s in stages)
    assert stages[1]["cmd"].strip().startswith("cat a.txt > b.txt && ")
    assert stages[1]["peak_rss_mb"] >= 200 and stages[0].get("peak_rss_mb", 0.0) < 200
    assert paper_speedup.train_overrides("python -m pipeline.train algo=ppo seed=1") == ["algo=ppo", "seed=1"]
    assert paper_speedup.train_overrides("python -m pipeline.evaluate algo=ppo") is None
    # the per-variant stages of dvc.yaml: train counts, evaluate does not
    assert paper_speedup.train_overrides("python -m pipeline.variant variant.stage=train algo=ppo") == [
        "variant.stage=train", "algo=ppo"]
    assert paper_speedup.train_overrides("python -m pipeline.variant variant.stage=evaluate algo=ppo") is None


def test_time_profile_hand_computed():
    # 2 seeds: train 100 s + evaluate 20 s = 60 s per seed; the other 30 s are fixed; (900 - 30) // 60 = 14
    stages = [
        {"name": "params", "start_s": 5.0, "wall_s": 5.0},
        {"name": "train@ppo-none", "start_s": 10.0, "wall_s": 100.0, "cells": 2, "loop_s": 180.0},
        {"name": "evaluate@ppo-none", "start_s": 110.0, "wall_s": 20.0},
        {"name": "report", "start_s": 130.0, "wall_s": 20.0},
    ]
    text = paper_speedup.time_profile(stages, 150.0, seeds=2, cores=2)
    assert "**14 seeds** per variant fit in 15 min" in text
    assert "| train | 1 | 100.0 | 67% | 1.80 of 2 |" in text
    assert "**2.5 min** wall (goal ≤ 15 min: met)" in text
    # 2 seeds in 2.5 min; 60 s of train + evaluate per seed
    assert "Seeds per minute (per variant, trained and evaluated): 0.80 over the whole run, 1.00 at the margin" in text


def test_floor_table_hand_computed():
    # ppo: 600,000 env steps at a 100 us floor on 2 cores = 30 s (0.5 min) against 120 s of train stages: 4x;
    # ddpg: 160,000 at 75 us / 2 = 6 s (0.1 min) against 30 s: 5x; the pipeline's 360 s over the 36 s floor: 10x
    stages = [
        {"name": "train@ppo-none", "wall_s": 60.0, "env_steps": 300_000},
        {"name": "train@ppo-lyapunov", "wall_s": 60.0, "env_steps": 300_000},
        {"name": "train@ddpg-none", "wall_s": 30.0, "env_steps": 160_000},
        {"name": "evaluate@ppo-none", "wall_s": 20.0},
    ]
    floors = {"ppo": {"floor_us": 100.0, "mflop_per_step": 8.4, "gflops": 84.0},
              "ddpg": {"floor_us": 75.0, "mflop_per_step": 6.0, "gflops": 80.0}}
    rows = {r[0]: r[1:] for r in table_rows(paper_speedup.floor_table(stages, 360.0, 2, floors), "algo")}
    assert rows["ppo"] == ["600,000", "8.40", "84.0", "100", "0.5", "2.0", "4.00"]
    assert rows["ddpg"] == ["160,000", "6.00", "80.0", "75", "0.1", "0.5", "5.00"]
    assert rows["**whole pipeline**"] == ["760,000", "", "", "", "0.6", "6.0", "10.00"]


def test_baseline_table_hand_computed():
    # the same 2-seed matrix: the old code 300 s (train 200), this tree 150 s (train 100): 2x, 0.40 -> 0.80 seeds/min
    old = ([{"name": "train@ppo-none", "start_s": 10.0, "wall_s": 200.0, "peak_rss_mb": 700.0},
            {"name": "evaluate@ppo-none", "start_s": 210.0, "wall_s": 60.0},
            {"name": "report", "start_s": 270.0, "wall_s": 30.0}], 300.0)
    new = ([{"name": "train@ppo-none", "start_s": 10.0, "wall_s": 100.0, "peak_rss_mb": 650.0},
            {"name": "evaluate@ppo-none", "start_s": 110.0, "wall_s": 20.0},
            {"name": "report", "start_s": 130.0, "wall_s": 20.0}], 150.0)
    rows = {r[0]: r[1:] for r in table_rows(paper_speedup.baseline_table("abc1234", 2, new, old), "stage kind")}
    assert rows["train"] == ["200.0", "100.0", "2.00×"]
    assert rows["evaluate"] == ["60.0", "20.0", "3.00×"]
    assert rows["the rest (dvc, params, build_world)"] == ["10.0", "10.0", "1.00×"]
    assert rows["**dvc repro --force**"] == ["300.0", "150.0", "2.00×"]
    assert rows["seeds per minute"] == ["0.40", "0.80", "2.00×"]
    assert rows["peak RSS MB per process"][:2] == ["700", "650"]


@pytest.mark.skipif(shutil.which("git") is None, reason="git archive needs git")
def test_small_matrix_of_an_exported_commit(tmp_path):
    # HEAD's files, as the baseline comparison exports a9204c9's, narrowed to 2 seeds with params.yaml recomposed
    copy = paper_speedup.export_commit("HEAD", tmp_path / "old")
    assert (copy / "dvc.yaml").is_file() and (copy / ".dvc" / "config.local").is_file()
    paper_speedup.small_matrix(copy, 2)
    assert paper_speedup.compose([], copy).report.matrix.seed == [0, 1]
    assert yaml_seeds(copy / "params.yaml") == [0, 1]


def yaml_seeds(path: Path) -> list[int]:
    from omegaconf import OmegaConf

    return list(OmegaConf.load(path).report.matrix.seed)


@needs_sb3
def test_time_to_solve_tiny(tmp_path):
    # every candidate of two algos on both sides, through train_vs_sb3's worker, and the two tables
    import torch

    from benchmarks import time_to_solve

    assert set(time_to_solve.PRESETS) == set(train_vs_sb3.ALGOS)  # --algos all has a search for every row
    report, threads = tmp_path / "b.md", torch.get_num_threads()
    try:
        time_to_solve.main(
            ["--override", "experiment=smoke", "--algos", "ppo", "sac", "--cap", "1", "--eval-every", "64",
             "--eval-episodes", "4", "--target", "0.0", "--inprocess", "--report", str(report)]
        )
    finally:
        torch.set_num_threads(threads)  # a 2-thread candidate ran in this process
    text = section(report, "solve")
    summary = table_rows(text, "algo")
    assert [r[0] for r in summary] == ["PPO", "SAC"]
    # target 0: the first evaluation reaches it, so every candidate has a time and each side a best
    assert all(r[1].split(":")[0] in {p.name for p in time_to_solve.PRESETS[r[0].lower()]} for r in summary)
    assert all(r[5] in ("met", "missed") for r in summary), summary
    every = table_rows(text[text.index("Every candidate") :], "algo")
    assert [(r[0], r[1]) for r in every] == [
        (x.upper(), p.name) for x in ("ppo", "sac") for p in time_to_solve.PRESETS[x]
    ]
    assert all(" s (" in c for r in every for c in r[3:5]), every


def sb3_venv(cfg, num_envs: int = 2):
    """Our SB3 VecEnv adapter over cfg's world, as train_vs_sb3's SB3 worker builds it."""
    import envs
    from envs.sb3 import Sb3NavVecEnv

    return Sb3NavVecEnv(envs.make(cfg.env, num_envs, backend="batched", seed=0))


@needs_sb3
def test_td3_tuned_candidate_is_the_preset_on_both_sides():
    # time_to_solve's "tuned" TD3 candidate is experiment=td3_tuned's change, and SB3 gets it as its own arguments
    from omegaconf import OmegaConf

    from benchmarks import time_to_solve

    tuned = next(p for p in time_to_solve.PRESETS["td3"] if p.name == "tuned")
    ours = train_vs_sb3.compose_cfg("td3", list(tuned.overrides))
    preset = train_vs_sb3.compose_cfg("td3", ["experiment=td3_tuned"])
    assert OmegaConf.to_container(ours.algo) == OmegaConf.to_container(preset.algo)
    plain = sb3_hparams.shared_hparams("td3", train_vs_sb3.compose_cfg("td3", []))
    hp = sb3_hparams.shared_hparams("td3", ours)
    assert (plain["gradient_steps"], plain["noise"]["std"]) == (1, 0.1)
    assert (hp["gradient_steps"], hp["noise"]["std"]) == (2, 0.2)
    venv = sb3_venv(ours)
    kwargs = sb3_hparams.sb3_arguments("td3", hp, venv)
    venv.close()
    assert kwargs["gradient_steps"] == 2 and kwargs["action_noise"].noises[0]._sigma.tolist() == [0.2, 0.2]


@needs_sb3
def test_the_sb3_map_reads_only_keys_our_config_has_and_passes_only_arguments_sb3_takes():
    # PARAMS is data: each row's key is in the composed config of every algo it names, and its SB3 argument is
    # one the algo's SB3 class (or its policy, for policy_kwargs) accepts
    import inspect

    import stable_baselines3
    from omegaconf import OmegaConf

    for algo, spec in sb3_hparams.ALGOS.items():
        cfg = train_vs_sb3.compose_cfg(algo, [])
        rows = [p for p in sb3_hparams.PARAMS if algo in p.algos]
        assert len({p.name for p in rows}) == len(rows), algo  # one number a name
        absent = [p.ours for p in rows
                  if p.ours and OmegaConf.select(cfg, p.ours, default=KeyError) is KeyError]
        assert absent == [], (algo, absent)
        cls = getattr(stable_baselines3, spec.sb3)
        policy = spec.policy() if callable(spec.policy) else cls.policy_aliases[spec.policy]
        takes = [*inspect.signature(cls).parameters]
        takes += [f"policy_kwargs.{k}" for k in inspect.signature(policy).parameters]
        unknown = [p.sb3 for p in rows
                   if p.sb3 and not any(p.sb3 == t or p.sb3.startswith(f"{t}.") for t in takes)]
        assert unknown == [], (algo, unknown)


def _verdict_power(tmp_path, *args: str) -> subprocess.CompletedProcess:
    """benchmarks/verdict_power.py on a report's results/seeds.csv as the report writes it: 10 seeds a variant,
    success from random starts PPO 98% either way, DDPG 80% -> 95%, each seed's spread 2 pp."""
    rng = np.random.default_rng(0)
    rows = [["variant", "algo", "shaping", "experiment", "seed", "group", "measure", "value"]]
    means = {"ppo-none": 0.98, "ppo-lyapunov": 0.98, "ddpg-none": 0.8, "ddpg-lyapunov": 0.95}
    for variant, mean in means.items():
        algo, shaping = variant.split("-")
        rows += [[variant, algo, shaping, "paper", s, "random", "success_rate",
                  float(np.clip(mean + rng.normal(0, 0.02), 0, 1))] for s in range(10)]
        rows += [[variant, algo, shaping, "paper", s, "origin", "success_rate", 0.0] for s in range(10)]
    seeds_csv = tmp_path / "seeds.csv"
    with open(seeds_csv, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "verdict_power.py"), "--seeds-csv",
                           str(seeds_csv), *args], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def test_verdict_power_assurance_sizes_one_question(tmp_path):
    # --assurance: plug-in power and assurance per seed count, then AdaStop's expected seeds; DDPG's 15 pp against
    # a 2 pp spread: every resampled truth keeps a clear effect, so both decide nearly always from 5 seeds a side
    proc = _verdict_power(tmp_path, "--assurance", "ddpg", "--seeds", "5", "10", "--populations", "10", "--sims",
                          "20", "--adastop", "5:2", "--seq-sims", "3")
    table = table_rows(proc.stdout, "design")
    assert [(r[0], r[1]) for r in table[:2]] == [("fixed", "5"), ("fixed", "10")]
    for r in table[:2]:
        assert float(r[2].rstrip("%")) >= 90.0 and float(r[3].rstrip("%")) >= 90.0
    assert table[2][0] == "AdaStop, 5 per interim, <= 2 (at most 10)" and 5.0 <= float(table[2][1].split()[0]) <= 10.0


def test_verdict_power_from_a_reports_seeds_csv(tmp_path):
    # the committed-report path: per-seed values as the report writes them (results/seeds.csv)
    proc = _verdict_power(tmp_path, "--sims", "20", "--seq-sims", "3", "--seeds", "10")
    assert "ddpg-none 10 seeds mean" in proc.stdout and "family of 2 questions" in proc.stdout
    table = table_rows(proc.stdout, "design")
    assert [r[0] for r in table] == ["fixed, 10 seeds a side", "sequential (AdaStop, 5 per interim, <= 5)"]
    # every cell a rate; the fixed design's power per question (ddpg, ppo): DDPG's 15 pp against a 2 pp spread
    # decides nearly always
    fixed = table[0]
    assert all(c.endswith("%") for c in (fixed[1], fixed[2], fixed[5]))
    ddpg, ppo = (float(x.rstrip("%")) for x in fixed[3].split(" · "))
    assert ddpg >= 50.0 and 0.0 <= ppo <= 100.0 and float(fixed[4]) == 10.0
    # no --seeds values: AdaStop's row alone (its rates, without the fixed designs' hours of exact tests)
    alone = table_rows(_verdict_power(tmp_path, "--seq-sims", "3", "--seeds").stdout, "design")
    assert [r[0] for r in alone] == ["sequential (AdaStop, 5 per interim, <= 5)"]


def test_update_batching_tiny(capsys):
    from benchmarks import update_batching

    update_batching.main(["--seeds", "1", "2", "--updates", "4", "--ppo-steps", "500", "--ppo-rounds", "1"])
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [r.split(" | ")[0] for r in rows] == ["| 1", "| 2"]
    assert all(float(x) > 0 for r in rows for x in r.strip("| ").split(" | ")[1:])
    for mode in ("fp32", "bf16"):
        assert any(line.startswith(f"| {mode} |") and line.endswith("x |") for line in out.splitlines())
    assert "fused Adam + Polyak over one seed's parameters" in out


@pytest.mark.parametrize("text", [b"variant,seed\n\x80\x81\n", b"variant,algo\nppo-none,ppo\n",
                                  b"variant,algo,shaping,experiment,seed,group,measure,value\n"
                                  b"ppo-none,ppo,none,paper,0,random,success_rate,7.5\n"])
def test_verdict_power_refuses_a_damaged_seeds_csv_in_one_sentence(tmp_path, text):
    """Issue 35 (Low): bytes that are no text, missing columns, or a rate outside [0, 1] were tracebacks."""
    import importlib

    sys.path.insert(0, str(ROOT / "benchmarks"))
    verdict_power = importlib.import_module("verdict_power")
    path = tmp_path / "seeds.csv"
    path.write_bytes(text)
    with pytest.raises(SystemExit) as exit_:
        verdict_power.observed("paper", path)
    assert str(exit_.value.code).startswith(f"error: --seeds-csv = '{path}' is invalid: ")  # the ConfigError form


def test_floor_counts_every_product_of_a_forward_and_backward_by_hand():
    """benchmarks/floor.py (issue 36): a 26-512-2 tanh MLP on a batch of 32, input without grad. By hand, 2 m k n a
    product: forward 32x26 @ 26x512 and 32x512 @ 512x2; backward, layer 2's grad input (32x2 @ 2x512) and grad
    weight (2x32 @ 32x512), layer 1's grad weight only (512x32 @ 32x26; the input needs none)."""
    import torch

    from benchmarks.floor import MatmulLog, product_flops, replay_seconds

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(26, 512), torch.nn.Tanh(), torch.nn.Linear(512, 2))
    x = torch.randn(32, 26)
    with MatmulLog() as log:
        net(x).square().sum().backward()
    forward = 2 * 32 * 26 * 512 + 2 * 32 * 512 * 2
    backward = 2 * 32 * 2 * 512 + 2 * 2 * 32 * 512 + 2 * 512 * 32 * 26
    assert log.flops == forward + backward == 1_900_544
    assert sum(log.calls.values()) == 5
    with MatmulLog() as batched:  # a bmm counts its batch: 3 x 2 m k n
        torch.bmm(torch.randn(3, 4, 5), torch.randn(3, 5, 6))
    assert batched.flops == 3 * 2 * 4 * 5 * 6 == product_flops((3, 4, 5), (3, 5, 6))
    assert any(a[1] != (a[0][1], 1) for _, a, _, _ in log.calls)  # a transposed factor is replayed as one
    seconds = replay_seconds(log.calls, repeats=1, min_calls=2)
    assert 0 < seconds < 1


def test_train_profile_writes_the_floor_beside_the_measured(tmp_path, monkeypatch):
    """train_profile's section has, per algorithm, MFLOP per env step, the matmul rate at its shapes, the floor and
    measured / floor (issue 36), on a tiny budget."""
    from benchmarks import train_profile

    report = tmp_path / "bench.md"
    monkeypatch.setattr(sys, "argv", ["train_profile.py", "experiment=smoke", "--report", str(report),
                                      "--env-steps", "600", "--algos", "ppo", "ddpg"])
    train_profile.main()
    rows = table_rows(section(report, "floor"), "algo")
    assert [r[0] for r in rows] == ["ppo", "ddpg"]
    for r in rows:
        mflop, gflops, floor_us, measured_us, ratio = (float(x.replace(",", "")) for x in r[-5:])
        assert mflop > 0 and gflops > 0 and 0 < floor_us
        assert ratio == pytest.approx(measured_us / floor_us, rel=0.02, abs=0.01)


def test_compile_trial_tiny(tmp_path):
    """compile_trial (issue 36) writes a row per path: the LiDAR cast at N = 1 and 16, two actors' forward, the
    update of each algorithm asked for; eager and compiled times, a warm-up and the bit-identity column."""
    from benchmarks import compile_trial

    report = tmp_path / "bench.md"
    compile_trial.main(["--seconds", "0.05", "--updates", "2", "--algos", "ddpg", "--report", str(report)])
    rows = table_rows(section(report, "compile"), "path")
    assert [r[0].split(" (")[0].split(",")[0] for r in rows] == [
        "LiDAR cast", "LiDAR cast", "ppo actor forward", "ddpg actor forward", "ddpg update"]
    for r in rows:
        assert float(r[1].split()[0]) > 0 and float(r[2].split()[0]) > 0 and float(r[4]) > 0
        assert r[5] == "yes" or r[5].startswith("no (")


def test_compile_trial_compares_outputs_exactly():
    """versus() calls 0 a bit-identical pair and reports the largest difference otherwise."""
    import torch

    from benchmarks import compile_trial

    x = torch.tensor([1.0, 2.0])
    same = compile_trial.versus(lambda t: t * 3, lambda t: t * 3, (x,), 0.01, rounds=1)
    off = compile_trial.versus(lambda t: t * 3, lambda t: t * 3 + 0.25, (x,), 0.01, rounds=1)
    assert same["diff"] == 0 and off["diff"] == 0.25
    assert compile_trial.row("p", same, 1e6, "µs")[-1] == "yes"
    assert compile_trial.row("p", off, 1e6, "µs")[-1] == "no (2.5e-01)"


def test_paper_speedup_measures_each_algorithms_floor_in_process():
    """--full-repro prices the matrix at floors measured in its own process: the default config's trainer."""
    floors = paper_speedup.measure_floors(["ddpg"])
    f = floors["ddpg"]
    assert set(floors) == {"ddpg"} and f["floor_us"] > 0 and f["gflops"] > 0
    # DDPG at the paper's networks, batch 32, one update per vector step of 16 envs: ~6 MFLOP per env step
    assert 4 < f["mflop_per_step"] < 8


def test_compiled_step_tiny(tmp_path):
    """compiled_step (issue 36) writes, per world, the four paths eager beside compiled (gym at N = 1, the VecEnv
    at N = 1 and 16, gym's make_vec at 16) and each kernel's cold build, load and agreement with eager."""
    from benchmarks import compiled_step

    report = tmp_path / "bench.md"
    compiled_step.main(["--seconds", "0.02", "--rounds", "1", "--envs", "turtlebot3_stage2", "--agree", "30",
                        "--report", str(report)])
    text = section(report, "compiled_step")
    rows = table_rows(text, "world")
    assert [r[1].split(" (")[0] for r in rows] == ["gymnasium.make, N = 1", "VecEnv step, N = 1",
                                                   "VecEnv step, N = 16", "gymnasium.make_vec, N = 16"]
    for r in rows:
        assert float(r[2].replace(",", "")) > 0 and float(r[3].replace(",", "")) > 0 and r[4].endswith(")")
    warm = table_rows(text, "kernel of")
    assert [w[1] for w in warm] == ["1", "16"]
    for w in warm:
        # a cold build compiles (seconds); a load reads the package; eager and compiled agree to float32 rounding
        assert float(w[2]) > float(w[3]) > 0 and float(w[4]) < 1e-3 and w[5] == "yes"
