"""pipeline.adaptive end to end on the smoke budget: seeds in groups through pipeline.variant, AdaStop's decisions
after each interim, the report over the seeds used; a rerun runs no cell again; bad input writes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import stage_cli

ROOT = Path(__file__).resolve().parents[2]


def _args(tmp: Path, *extra: str) -> list[str]:
    return ["experiment=smoke", "report.matrix.algo=[ppo]", "adaptive.group=2", "adaptive.interims=2",
            "adaptive.permutations=100", f"artifacts_dir={tmp / 'artifacts'}", f"reports_dir={tmp / 'reports'}",
            f"tracking.uri=sqlite:///{tmp / 'mlflow.db'}", "report.rliable.reps=100", "report.verdict.power.sims=20",
            "variant.jobs=2", "train.progress=false", *extra]


def test_adaptive_trains_in_groups_decides_and_reports(tmp_path):
    proc = stage_cli("pipeline.adaptive", tmp_path, *_args(tmp_path), timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    # 2 seeds a side cannot reject at any interim (the smallest permutation p is 1/6): AdaStop runs both interims
    # and calls the question "equal" at the last one
    assert result["interims"] == 2 and result["decisions"] == {"ppo-lyapunov": "equal"}
    assert result["seeds"] == {"ppo-none": [0, 1, 2, 3], "ppo-lyapunov": [0, 1, 2, 3]}
    lines = [line for line in proc.stderr.splitlines() if line.startswith("[adaptive]")]
    assert lines == [
        "[adaptive] interim 1/2: seeds 0-1 for ppo-none, ppo-lyapunov · ppo-lyapunov: continue",
        "[adaptive] interim 2/2: seeds 2-3 for ppo-none, ppo-lyapunov · ppo-lyapunov: equal",
    ]
    for variant in ("ppo-none", "ppo-lyapunov"):
        for seed in range(4):
            assert (tmp_path / f"artifacts/runs/smoke/{variant}/s{seed}/policy.pt").is_file()
            assert (tmp_path / f"artifacts/eval/smoke/{variant}/s{seed}/eval.json").is_file()
    md = (tmp_path / "reports/report.md").read_text()
    assert "**Sequential design.** The primary verdicts above are AdaStop's" in md
    assert "| 1 | 0-1 | ppo-none, ppo-lyapunov | 4 | ppo-lyapunov: continue |" in md
    assert "| 2 | 2-3 | ppo-none, ppo-lyapunov | 4 | ppo-lyapunov: equal |" in md
    assert "inconclusive (AdaStop: undecided at its last interim)" in md
    metrics = json.loads((tmp_path / "reports/metrics.json").read_text())
    primary = metrics["ppo"]["random"]["success_rate"]["improvement"]["lyapunov"]
    assert (primary["family"], primary["verdict"], primary["seeds_shaped"]) == ("primary", "inconclusive", 4)
    assert primary["p_difference_holm"] is None  # AdaStop decided it, not the fixed design's p-values

    # a rerun finds every cell done: nothing trains or evaluates again, the same decisions
    again = stage_cli("pipeline.adaptive", tmp_path, *_args(tmp_path), timeout=1200)
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads(again.stdout.strip().splitlines()[-1])["decisions"] == result["decisions"]
    assert "| 1 | 0-1 | ppo-none, ppo-lyapunov | 0 | ppo-lyapunov: continue |" in \
        (tmp_path / "reports/report.md").read_text()


def test_adaptive_bad_input_is_one_sentence_and_writes_nothing(tmp_path, capsys):
    # in-process through run_stage, the stage's own exit path (the CLI's is tested in test_bad_input)
    from hydra import compose, initialize_config_dir

    from pipeline import adaptive
    from pipeline.cli import run_stage

    for extra, message in (
        ("adaptive.group=1", "error: adaptive.group = 1 is invalid: must be an integer >= 2"),
        ("adaptive.permutations=6", "error: adaptive.permutations = 6 is invalid: must be an integer > C(2 group, "
                                    "group) = 6"),
        ("report.matrix.shaping=[lyapunov]", "error: report.matrix.shaping = ['lyapunov'] is invalid: must hold "
                                             "'none'"),
        # a typo in the primary's group is refused before the first interim trains anything
        ("report.verdict.primary.group=randon", "error: report.verdict.primary.group = 'randon' is invalid: must be "
                                                "one of the groups these runs have: origin, random, train"),
    ):
        with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=_args(tmp_path, extra))
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_:
            run_stage(adaptive.run, cfg)
        err = capsys.readouterr().err
        assert exit_.value.code == 2, err[-2000:]
        errors = [line for line in err.splitlines() if line.startswith("error:")]
        assert len(errors) == 1 and errors[0].startswith(message), err[-2000:]
        assert not any(tmp_path.iterdir()), sorted(p.name for p in tmp_path.iterdir())


def _study(shaped, baseline, interims=2):
    """pipeline.adaptive.Study as the stage builds it (5 seeds a side per interim, alpha 0.05), fed one question
    (shaped index 0, baseline index 1) group by group; returns (study, decision after each interim)."""
    from omegaconf import OmegaConf

    from pipeline import adaptive

    cfg = OmegaConf.create({"adaptive": {"group": 5, "interims": interims, "permutations": 10000},
                            "report": {"verdict": {"alpha": 0.05}}})
    study = adaptive.Study(cfg, [(0, 1)], agents=2, seed=0)
    seen = []
    for k in range(interims):
        study.update([np.array(shaped[:5 * k + 5]), np.array(baseline[:5 * k + 5])])
        seen.append(study.decision((0, 1)))
        if study.is_finished:
            break
    return study, seen


def test_each_question_goes_to_adastop_once_and_reads_back_oriented():
    high, low = [0.9, 0.92, 0.94, 0.96, 0.98], [0.1, 0.12, 0.14, 0.16, 0.18]
    study, seen = _study(high, low)
    # fully separated groups: |difference| is the largest of all C(10, 5) = 252 relabellings, above the first
    # interim's boundary (alpha * 1/K = 2.5% of 252 is 6.3: 6 values may lie above it)
    assert seen == ["larger"] and study.is_finished
    assert [tuple(c) for c in study.comparator.comparisons] == [(0, 1)]
    # the same data the other way round: "smaller" for the shaped variant (the lower tail, through |difference|)
    assert _study(low, high)[1] == ["smaller"]
    # no difference at all: open after the first interim, "equal" (inconclusive) at the last
    same = [0.5, 0.6, 0.7, 0.8, 0.9] * 2
    undecided, seen = _study(same, list(same))
    assert seen == ["continue", "equal"] and undecided.is_finished


def test_the_boundary_is_drawn_from_absolute_differences():
    from omegaconf import OmegaConf

    from pipeline import adaptive

    cfg = OmegaConf.create({"adaptive": {"group": 5, "interims": 3, "permutations": 10000},
                            "report": {"verdict": {"alpha": 0.05}}})
    study = adaptive.Study(cfg, [(0, 1)], agents=2, seed=0)
    assert study.open_variants == [0, 1]  # before the first interim: every variant of a question
    x, y = np.array([0.3, 0.9, 0.5, 0.7, 0.6]), np.array([0.4, 0.8, 0.55, 0.65, 0.2])
    study.update([x, y])
    assert study.decision((0, 1)) == "continue" and study.open_variants == [0, 1]
    own = np.array(study.comparator.mean_diffs[str(np.array((0, 1)))])
    # all 252 relabellings, the observed one first (mean x - mean y = 0.6 - 0.52 = 0.08), kept signed for the next
    # interim's sums
    assert len(own) == 252 and own[0] == pytest.approx(0.08) and (own < 0).any()
    # first interim, alpha * 1/3 = 1.67% of 252 = 4.2: P(T > t) = (251 - i) / 252 <= 1/60 first at sorted index 247,
    # so the boundary is the 5th largest |difference| of the 252 (the signed maximum would take the 5th largest
    # signed one, a different value here)
    absolute, signed = np.sort(np.abs(own))[247], np.sort(own)[247]
    assert study.comparator.boundary[0][1] == absolute and absolute != signed
    with pytest.raises(ValueError, match="expected values of 2 variants, got 1"):
        study.update([x])
