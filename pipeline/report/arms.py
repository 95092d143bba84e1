"""What a report compares, as data: its arms (each a set of cells, one variant's seeds) and its questions (a treated
arm against a baseline arm). Every report is one of these fed through summarise -> verdicts -> render:

- the main report (and a pooled one, whose cells come from several experiments' run dirs): an arm per variant of
  report.matrix, a question per shaping against `none` of the same algorithm;
- which algorithm? (the main report's second family): per shaping, every pair of its algorithms, on the primary
  measure;
- a sequential study (pipeline.adaptive): the main report's arms and questions, its primaries decided by AdaStop
  (`Sequential`, handed over by the stage, not read from config);
- a contrast report (report.contrast): per variant of report.matrix one arm per experiment, a question per variant,
  the treatment experiment's seeds against the baseline experiment's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig, OmegaConf

from envs.config import require, to_dict
from pipeline.cells import Cell, cells, with_values
from pipeline.report.hypotheses import VERDICTS
from pipeline.report.inputs import run_value
from pipeline.report.measures import BASELINE, algo_label, label

SHAPING, CONTRAST = "shaping", "contrast"
ALGORITHM = "algorithm"
"""A question between two algorithms of one shaping (the paper's "PPO beats DDPG"): asked of the primary measure
only, in a Holm family of its own."""
CONTRAST_ARMS = ("baseline", "treatment")


@dataclass(frozen=True)
class Question:
    """One comparison a report asks of every measure: the treated arm's seeds against the baseline arm's."""

    treated: str
    """The treated arm's name (a key of Spec.arms)."""
    baseline: str
    subject: str
    """What the question is about: the algorithm (main report) or the variant (contrast), the verdict table's first
    column and metrics.json's first key."""
    treatment: str
    """What is varied: the shaping (main report) or the treatment's value of the contrast key."""
    control: str
    """The baseline's value of what is varied: `none`, or the baseline's value of the contrast key."""
    title: str
    """The subject as the verdict tables write it: "PPO", "ppo-none", "w/o RS"."""
    named: str
    """The word a difference is named for: "shaping better", "gazebo worse", "PPO better"."""
    between: str = SHAPING
    """What the question varies: SHAPING, CONTRAST (an experiment's config key) or ALGORITHM."""


@dataclass(frozen=True)
class Sequential:
    """A sequential study's design and AdaStop's decision per primary question (pipeline.adaptive): these verdicts
    replace the fixed design's for the primaries, whose seeds were chosen by the interim decisions."""

    method: str
    alpha: float
    group: int
    max_interims: int
    permutations: int
    interims: list[dict[str, Any]]
    """Per interim: its number, seeds, the variants that got them, the cells it trained and the decisions after it."""
    decisions: dict[str, str]
    """Treated variant -> its primary verdict (one of hypotheses.VERDICTS)."""


@dataclass(frozen=True)
class Contrast:
    """A contrast report's key, its two experiments and the key's value in each."""

    key: str
    experiments: tuple[str, str]
    """(baseline, treatment) experiments."""
    values: tuple[Any, Any]
    """(baseline, treatment) values of the key, as the runs' config.yaml holds them."""

    @property
    def names(self) -> tuple[str, str]:
        """(treatment, baseline) values as the tables name the arms: "gazebo", "uniform"."""
        return str(self.values[1]), str(self.values[0])


@dataclass(frozen=True)
class Spec:
    """A report's arms and questions."""

    kind: str
    """SHAPING (shapings of one algorithm compared) or CONTRAST (two experiments compared per variant)."""
    arms: dict[str, list[Cell]]
    """Arm name -> its cells, in the report's order. The name seeds the arm's resampling."""
    questions: list[Question]
    sequential: Sequential | None = None
    contrast: Contrast | None = None
    variants: list[str] = field(default_factory=list)
    """report.matrix's variants (algo-shaping) the arms hold."""

    @property
    def cells(self) -> list[Cell]:
        return [c for cs in self.arms.values() for c in cs]

    @property
    def labels(self) -> tuple[str, str]:
        """(treated, baseline) as the tables name the two sides of a question."""
        return self.contrast.names if self.contrast else ("shaped", "unshaped")

    @property
    def columns(self) -> tuple[str, str]:
        """The verdict tables' first two headers: what a question is about, and what it varies."""
        return ("variant", "arms") if self.contrast else ("algorithm", "shaping")



def shaping_questions(variants: dict[str, tuple[str, str]]) -> list[Question]:
    """A question per shaped variant (name -> (algo, shaping), in order) of an algorithm that has a `none` variant:
    the shaped against it. The main report's rule, and recount's over a committed report's variants."""
    return [Question(n, f"{a}-{BASELINE}", a, s, BASELINE, algo_label(a), SHAPING)
            for n, (a, s) in variants.items() if s != BASELINE and f"{a}-{BASELINE}" in variants]


def algorithm_questions(variants: dict[str, tuple[str, str]]) -> list[Question]:
    """Which algorithm? Every pair of algorithms (in matrix order) per shaping both were trained with, over
    variants name -> (algo, shaping): the main report's rule, and recount's over a committed report's variants."""
    algos = list(dict.fromkeys(a for a, _ in variants.values()))
    shapings = list(dict.fromkeys(s for _, s in variants.values()))
    return [Question(f"{a}-{s}", f"{b}-{s}", s, a, b, label(a, s).removeprefix(algo_label(a) + " "), algo_label(a),
                     ALGORITHM)
            for s in shapings for i, a in enumerate(algos) for b in algos[i + 1:]
            if f"{a}-{s}" in variants and f"{b}-{s}" in variants]


def shaping_spec(cfg: DictConfig, sequential: Sequential | None = None) -> Spec:
    """The main (or pooled, or sequential) report: an arm per variant of report.matrix, a question per shaping of an
    algorithm that has a `none` run."""
    by_variant: dict[str, list[Cell]] = {}
    for c in cells(cfg):
        by_variant.setdefault(c.variant, []).append(c)
    algo = {c.variant: (c.algo, c.shaping) for cs in by_variant.values() for c in cs}
    questions = shaping_questions(algo) + algorithm_questions(algo)
    if sequential is not None:
        undecided = [q.treated for q in questions
                     if q.between == SHAPING and sequential.decisions.get(q.treated) not in VERDICTS]
        if undecided:
            raise ValueError(f"a sequential study needs a decision ({' | '.join(VERDICTS)}) for every shaped variant; "
                             f"{', '.join(undecided)} has none")
    return Spec(SHAPING, by_variant, questions, sequential=sequential, variants=list(by_variant))


def contrast_arms(cfg: DictConfig) -> tuple[str, str, str]:
    """report.contrast checked: (key, baseline experiment, treatment experiment)."""
    c = OmegaConf.select(cfg, "report.contrast")
    spec = to_dict(c) if c is not None else None
    ok = isinstance(spec, dict) and set(spec) == {"key", *CONTRAST_ARMS} and all(isinstance(v, str) and v
                                                                                 for v in spec.values())
    require(ok, "report.contrast", spec, "must be {key: <dotted config key>, baseline: <experiment>, "
            "treatment: <experiment>}")
    require(spec["baseline"] != spec["treatment"], "report.contrast.treatment", spec["treatment"],
            "must be another experiment than the baseline")
    return spec["key"], spec["baseline"], spec["treatment"]


def arm_cells(cfg: DictConfig, experiment: str) -> list[Cell]:
    """report.matrix's cells as `experiment` trained and evaluated them (its run dirs)."""
    return cells(with_values(cfg, {"experiment_name": experiment, "report.sources": None}))


def _check_values(key: str, by_arm: dict[str, list[Cell]]) -> tuple[Any, Any]:
    """The key's value in each arm: one value per arm, and two different ones (else there is nothing to contrast)."""
    values = {}
    for arm, cs in by_arm.items():
        seen = {repr(run_value(c, key)) for c in cs}
        require(len(seen) == 1, "report.contrast.key", key, f"has {len(seen)} values among {arm}'s runs "
                f"({', '.join(sorted(seen))}); an arm's runs must share one")
        values[arm] = run_value(cs[0], key)
    require(values["baseline"] != values["treatment"], "report.contrast.key", key,
            f"is {values['baseline']!r} in both arms; the two experiments must differ in it")
    return values["baseline"], values["treatment"]


def contrast_cells(cfg: DictConfig) -> tuple[str, dict[str, list[Cell]]]:
    """report.contrast's key and each experiment's cells ("baseline", "treatment"), on the same seeds."""
    key, base, treat = contrast_arms(cfg)
    by_arm = {"baseline": arm_cells(cfg, base), "treatment": arm_cells(cfg, treat)}
    seeds = {arm: sorted(c.seed for c in cs) for arm, cs in by_arm.items()}
    require(seeds["baseline"] == seeds["treatment"], "report.contrast", to_dict(cfg.report.contrast),
            f"its arms hold seeds {seeds['baseline']} and {seeds['treatment']}; a contrast needs the same seeds")
    return key, by_arm


def contrast_spec(cfg: DictConfig, key: str, by_arm: dict[str, list[Cell]]) -> Spec:
    """A contrast report (its cells validated first, see contrast_cells): an arm per (variant, experiment), named
    "<variant> <value>", a question per variant."""
    values = _check_values(key, by_arm)
    contrast = Contrast(key, tuple(by_arm[a][0].experiment for a in CONTRAST_ARMS), values)
    treated, base = contrast.names
    require(treated != base, "report.contrast.key", key, f"reads {treated!r} in both arms once written out")
    variants = list(dict.fromkeys(c.variant for a in CONTRAST_ARMS for c in by_arm[a]))
    arms: dict[str, list[Cell]] = {}
    for arm, name in (("baseline", base), ("treatment", treated)):
        for v in variants:
            arms[f"{v} {name}"] = [c for c in by_arm[arm] if c.variant == v]
    questions = [Question(f"{v} {treated}", f"{v} {base}", v, treated, base, v, treated, CONTRAST) for v in variants]
    return Spec(CONTRAST, arms, questions, contrast=contrast, variants=variants)
