"""The report's verdicts: each family of questions (the primaries, the secondaries) decided under Holm
(pipeline/report/hypotheses.py), with its shift intervals and the seeds an undecided question would need; a
sequential study's primaries decided by its own method instead."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from omegaconf import DictConfig

from pipeline.report import hypotheses
from pipeline.report.summary import FAMILIES, PRIMARY, Comparison, Summary


def family(cfg: DictConfig, summary: Summary, name: str) -> list[Comparison]:
    """One family's verdicts (Holm at report.verdict.alpha over its questions), shift intervals at its first step's
    level, and the seeds each inconclusive question would need."""
    v = cfg.report.verdict
    alpha, members = float(v.alpha), [c for c in summary.comparisons if c.family == name]
    if not members:
        return []
    values = {(s.group, s.measure.key): s.values for s in summary.scores}
    level = alpha / len(members)  # Holm's first step: the strictest any question of the family meets
    adj_mean = hypotheses.holm([c.test.p_mean for c in members])
    out = []
    for c, (verdict, adj_d, adj_e), adj_m in zip(members, hypotheses.family([c.test for c in members], alpha),
                                                 adj_mean):
        per = values[(c.group, c.measure.key)]
        x, y = per[c.question.treated], per[c.question.baseline]
        pairs = np.subtract.outer(x, y)
        needed = assured = None
        if verdict == hypotheses.INCONCLUSIVE:
            needed, assured = (hypotheses.seeds_needed(x, y, c.measure.higher_is_better, c.margin, level,
                                                       list(v.power.grid), float(v.power.target), int(v.power.sims),
                                                       int(cfg.report.rliable.seed), assurance)
                               for assurance in (False, True))
        out.append(replace(c, verdict=verdict, p_difference_adj=adj_d, p_equivalence_adj=adj_e, p_mean_adj=float(adj_m),
                           within_margin=verdict in (hypotheses.BETTER, hypotheses.WORSE) and adj_e <= alpha,
                           shift=float(np.median(pairs)), shift_ci=hypotheses.shift_ci(x, y, level),
                           seeds_needed=needed, seeds_assured=assured))
    return out


def decide(cfg: DictConfig, summary: Summary) -> Summary:
    """Every question decided within its family; a sequential study's primaries by its method's decisions (its
    seeds were chosen by its interim decisions: the fixed design's tests do not hold for them)."""
    decided = {c.key: c for name in FAMILIES for c in family(cfg, summary, name)}
    seq = summary.spec.sequential
    if seq is not None:
        for k, c in decided.items():
            if c.family == PRIMARY:  # the algorithm family stays the fixed design's, as the secondaries
                decided[k] = replace(c, verdict=seq.decisions[c.question.treated], decided_by=seq.method,
                                     seeds_needed=None, seeds_assured=None)
    return replace(summary, comparisons=[decided[c.key] for c in summary.comparisons])
