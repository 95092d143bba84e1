"""Stage adaptive: seeds in groups until every primary question is decided, with AdaStop's family-wise control.

    python -m pipeline.adaptive experiment=adaptive [adaptive.group=5] [adaptive.interims=5]

A fixed design picks its seed count before it knows the effect; here the seeds come in groups of `adaptive.group`
per variant (interim k trains seeds first_seed + k * group ... + group - 1), and after each interim AdaStop
(Mathieu et al. 2023, `adastop`: a group-sequential permutation test over several comparisons) decides each primary
question (report.verdict.primary: one per algorithm, its shapings against `none`) or asks for another group. A
decided comparison stops adding seeds; the study stops when every one is decided, or after `adaptive.interims`
groups, where AdaStop calls what is left "equal". The family-wise error stays below report.verdict.alpha over all
interims and comparisons.

Every cell is trained and evaluated through pipeline.variant (same run dirs, same numbers as a fixed design's
cells, a killed cell resumes from its checkpoint), and a cell that already has its policy or its eval.json is not
run again: a rerun continues where the last one stopped. At the end the report stage runs over the seeds each
variant got, with AdaStop's primary verdicts and the interims (which seeds, which decisions) in report.md.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from omegaconf import DictConfig

from envs.config import is_int, require
from pipeline.cells import cells, with_values
from pipeline.cli import stage_main
from pipeline.params import recompose
from pipeline.report import hypotheses
from pipeline.report.measures import BASELINE, measure

# AdaStop's decisions for comparison (shaped, baseline) on values oriented so that higher is better
ADASTOP_VERDICTS = {"larger": hypotheses.BETTER, "smaller": hypotheses.WORSE, "equal": hypotheses.INCONCLUSIVE}


def _absolute_boundary_comparator():
    """adastop 0.1.3's MultipleAgentsComparator with the boundary taken from |permutation mean differences|, as
    upstream's compare_agents.py now takes it.

    adastop 0.1.3 rejects on the absolute mean difference (and drops, past the first interim, the relabellings whose
    absolute difference exceeded the last boundary), but draws the boundary from the signed maximum over the open
    comparisons of compute_mean_diffs' return value: one tail of a two-tailed statistic. partial_compare reads that
    return value for the boundary and nothing else; the signed sums that later interims add to stay in
    self.mean_diffs. So returning their absolute values is the whole change, at every interim."""
    from adastop import MultipleAgentsComparator

    class AbsoluteBoundary(MultipleAgentsComparator):
        def compute_mean_diffs(self, k, Z):
            signed = super().compute_mean_diffs(k, Z)
            return {comp: np.abs(np.asarray(d)) for comp, d in signed.items()}

    return AbsoluteBoundary


class Study:
    """AdaStop over the primary questions (shaped index, baseline index into the variants) at the full alpha, with an
    absolute-value boundary (_absolute_boundary_comparator); `update` feeds it, `decision` reads one question.

    It replaces a negated twin per question (each asked on the values and on the values negated, so the family's
    signed maximum was the absolute difference). That twin was exact only at the first interim, where every
    comparison enumerates all C(2n, n) relabellings in one order; past it adastop draws each comparison's
    continuations apart (correlation -0.45 between a question's and its twin's at interim 2), and the measured
    family-wise error over the pooled report's two questions was 130 of 2,500 studies, 5.2% [4.4%, 6.1%] (exact
    95%, benchmarks/verdict_power.py)."""

    def __init__(self, cfg: DictConfig, pairs: list[tuple[int, int]], agents: int, seed: int):
        a = cfg.adaptive
        self.agents = int(agents)
        questions = [(int(i), int(j)) for i, j in pairs]
        self.comparator = _absolute_boundary_comparator()(
            n=int(a.group), K=int(a.interims), B=int(a.permutations), comparisons=np.array(questions),
            alpha=float(cfg.report.verdict.alpha), beta=0, seed=seed)

    def update(self, values: list[np.ndarray]) -> None:
        """One interim: every variant's values so far (higher is better), in variant order."""
        if len(values) != self.agents:
            raise ValueError(f"expected values of {self.agents} variants, got {len(values)}")
        self.comparator.partial_compare({str(i): np.asarray(v, float) for i, v in enumerate(values)}, verbose=False)

    def decision(self, pair: tuple[int, int]) -> str:
        """"larger", "smaller", "equal" or "continue" for question `pair` (shaped against baseline)."""
        return self.comparator.decisions[str(np.array([int(pair[0]), int(pair[1])]))]

    @property
    def open_variants(self) -> list[int]:
        """Indices of the variants in a question still open; before the first update, every variant of a question."""
        return sorted({int(i) for p in self.comparator.current_comparisons for i in p})

    @property
    def is_finished(self) -> bool:
        return bool(self.comparator.is_finished)


def comparisons(cfg: DictConfig) -> tuple[list[str], list[tuple[int, int]]]:
    """The variants (algo-shaping) and each primary question as (shaped index, baseline index) into them."""
    m = cfg.report.matrix
    require(BASELINE in list(m.shaping) and len(m.shaping) > 1, "report.matrix.shaping", list(m.shaping),
            f"must hold '{BASELINE}' and at least one shaping to compare with it")
    agents = [f"{a}-{s}" for a in m.algo for s in m.shaping]
    pairs = [(agents.index(f"{a}-{s}"), agents.index(f"{a}-{BASELINE}")) for a in m.algo for s in m.shaping
             if s != BASELINE]
    return agents, pairs


def validate(cfg: DictConfig) -> None:
    """Every check a user can fail, before any cell runs: the design, the primary question, every cell's config."""
    from pipeline import report, variant

    a = cfg.adaptive
    require(is_int(a.interims) and a.interims >= 1, "adaptive.interims", a.interims, "must be an integer >= 1")
    require(is_int(a.group) and a.group >= 2, "adaptive.group", a.group, "must be an integer >= 2 (a permutation "
            "test needs seeds to permute)")
    require(is_int(a.first_seed) and a.first_seed >= 0, "adaptive.first_seed", a.first_seed,
            "must be an integer >= 0")
    least = math.comb(2 * a.group, a.group)
    require(is_int(a.permutations) and a.permutations > least, "adaptive.permutations", a.permutations,
            f"must be an integer > C(2 group, group) = {least} (AdaStop normalises wrongly with fewer)")
    require(is_int(a.seed) and 0 <= a.seed < 2**32, "adaptive.seed", a.seed, "must be an integer in [0, 2^32)")
    report.inputs.validate_verdict(cfg.report.verdict)
    # the primary's group must be one the evaluations will have, before any cell trains: the groups eval.json gets
    # (evaluate.starts, each also in every evaluate.worlds world) and the training return
    starts = [str(s) for s in cfg.evaluate.starts]
    worlds = [str(w) for w in (cfg.evaluate.get("worlds") or [])]
    report.inputs.check_primary(cfg, starts + [f"{s}.{w}" for s in starts for w in worlds] + ["train"])
    require(not cfg.report.sources, "report.sources", cfg.report.sources, "must be null: a sequential study "
            "trains its own seeds")
    comparisons(cfg)
    # every variant's first group, through each stage's own checks (a later group differs only in its seeds)
    for name, vcfg in variant_cfgs(cfg, seeds(cfg, 0), "train").items():
        variant.validate(vcfg)


def seeds(cfg: DictConfig, interim: int) -> list[int]:
    a = cfg.adaptive
    return [int(a.first_seed) + interim * int(a.group) + i for i in range(int(a.group))]


def variant_cfgs(cfg: DictConfig, seed_list: list[int], stage: str) -> dict[str, DictConfig]:
    """Each variant's config for `stage` over `seed_list`, composed as `python -m pipeline.variant` would be."""
    out = {}
    for name in comparisons(cfg)[0]:
        algo, shaping = name.split("-", 1)
        out[name] = recompose([f"algo={algo}", f"shaping={shaping}", f"variant.stage={stage}", "resume=true",
                               f"report.matrix.seed=[{','.join(map(str, seed_list))}]",
                               f"report.matrix.algo=[{algo}]", f"report.matrix.shaping=[{shaping}]"])
    return out


def _primary_values(cfg: DictConfig, name: str, seed_list: list[int]) -> np.ndarray:
    """The primary measure of `name`'s cells over `seed_list`, oriented so that higher is better."""
    from pipeline.report.inputs import load

    algo, shaping = name.split("-", 1)
    rcfg = with_values(cfg, {"report.matrix.algo": [algo], "report.matrix.shaping": [shaping],
                             "report.matrix.seed": seed_list})
    p = cfg.report.verdict.primary
    m = measure(str(p.measure))
    values = np.array([m.per_seed(r, str(p.group)) for r in load(rcfg, cells(rcfg))])
    return values if m.higher_is_better else -values


def _run_missing(vcfg: DictConfig, stage: str) -> int:
    """Run `stage` for this variant's cells that lack its marker; returns how many ran."""
    from pipeline import variant

    todo = [c.seed for c in cells(vcfg) if not variant.marker(stage, c).is_file()]
    if todo:
        variant.run(with_values(vcfg, {"report.matrix.seed": todo}))
    return len(todo)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Interims until AdaStop decides every primary question (or the last one); then the report."""
    from pipeline import report

    validate(cfg)
    a = cfg.adaptive
    agents, pairs = comparisons(cfg)
    study = Study(cfg, pairs, len(agents), int(a.seed))
    values = {name: np.zeros(0) for name in agents}
    used: dict[str, list[int]] = {name: [] for name in agents}
    interims = []
    for k in range(int(a.interims)):
        group = seeds(cfg, k)
        # the variants of the comparisons still open (all at the first interim) get this group
        active = [agents[i] for i in study.open_variants]
        ran = 0  # cells this interim trained (the rest were done by an earlier run of the study)
        for stage in ("train", "evaluate"):
            for name, vcfg in variant_cfgs(cfg, group, stage).items():
                if name in active:
                    count = _run_missing(vcfg, stage)
                    ran += count if stage == "train" else 0
        for name in active:
            values[name] = np.concatenate([values[name], _primary_values(cfg, name, group)])
            used[name] += group
        study.update([values[name] for name in agents])
        decisions = {agents[p[0]]: study.decision(p) for p in pairs}
        interims.append({"interim": k + 1, "seeds": group, "variants": active, "cells_run": ran,
                         "decisions": decisions})
        print(f"[adaptive] interim {k + 1}/{int(a.interims)}: seeds {group[0]}-{group[-1]} for "
              f"{', '.join(active)} · " + ", ".join(f"{n}: {d}" for n, d in decisions.items()),
              file=sys.stderr, flush=True)
        if study.is_finished:
            break
    final = {agents[p[0]]: study.decision(p) for p in pairs}
    design = report.Sequential("AdaStop", float(cfg.report.verdict.alpha), int(a.group), int(a.interims),
                               int(a.permutations), interims, {n: ADASTOP_VERDICTS[d] for n, d in final.items()})
    result = report.run(with_values(cfg, {"report.variant_seeds": used}), sequential=design)
    return {"interims": len(interims), "decisions": final, "seeds": used, **result}


if __name__ == "__main__":
    stage_main(run)
