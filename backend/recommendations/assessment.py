"""One assessment per task: a pure function of the task's :class:`Evidence`.

:func:`assess_task` fits the pair surface to the evidence's episode scores
(``models.surrogate``) and assesses it once; every screen and export reads this one
value, so one pair carries one number with one interval everywhere:

* ``pairs``: per pair (each candidate of the recommendation, and each recorded pair), the
  expected score of holding it for a session with its 95% interval (the posterior of
  the surface: mean +- 1.96 sd), the episodes recorded there, and, for candidates, the
  chance it is within ``delta`` of the best;
* the recommended pair (best expected score inside the bounds and the recorded range),
  its ``score`` (the same entry of ``pairs``), ``confidence`` and ``p_best``;
* ``alternatives``: the best pairs at least ``ALTERNATIVE_MIN_DISTANCE`` apart, the first
  of them the ``runner_up``, with the ``gap`` of the recommended pair over it;
* whether the recommended pair is ``confirmed`` (recorded at least ``CONFIRM_EPISODES``
  times: a clinician is never told to set a pair nobody has seen the patient use) and
  the ``best_recorded`` pair to show beside one that is not;
* the pair's place against the clinician's bounds (``at_limits``);
* the flags (``flat``, ``edge``, ``thin``) as facts: the words are written where the
  answer is assembled (``backend.recommendations.answer``).

The task's preferences (which of two pairs the patient felt better) condition the same
surface (``models.comparisons``, ADR 0026), so they move every number above at once.

Assessments are kept in-process by the evidence's fingerprint and the seed (the same
data gives the same assessment; stored samples never change), without the episodes'
outcome metrics (``Evidence.slim``): a hit is answered with the asking request's evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from backend.errors import Invalid, NoData
from backend.lru import LRU
from backend.recommendations.evidence import Evidence, Pair
from models.objective import MIN_DELTA
from models.stats import Z975 as Z95  # the surface's posterior is Gaussian

if TYPE_CHECKING:  # models.surrogate imports torch: the web process loads it on first use
    from models.surrogate import Assessment, Bounds, EdgeNote, PairSurrogate

#: Episodes at the recommended pair before it counts as confirmed (below it: "to confirm").
CONFIRM_EPISODES = 2
ALTERNATIVES = 3  # alternative pairs reported
ALTERNATIVE_MIN_DISTANCE = 5.0  # threshold units (Euclidean) between reported pairs
_CACHE: LRU[TaskAssessment] = LRU(64)
#: surfaces fitted to episodes, by the episodes and the fit box: a new preference
#: conditions the kept fit again instead of fitting it again (its hyperparameters are the
#: episodes' alone, ADR 0026)
_FITS: LRU[PairSurrogate] = LRU(64)


@dataclass(frozen=True)
class PairScore:
    """The expected score of holding one pair for a session, as every screen shows it."""

    biceps_threshold: float
    triceps_threshold: float
    mean: float
    ci_low: float
    ci_high: float
    sd: float
    episodes: int  # recorded at the pair
    candidate: bool  # a pair the recommendation may be (inside the bounds and recorded range)
    p_within_delta: float | None  # of a candidate: chance it is within delta of the best

    @property
    def pair(self) -> Pair:
        return (self.biceps_threshold, self.triceps_threshold)

    def interval(self) -> dict[str, float]:
        return {"mean": self.mean, "ci_low": self.ci_low, "ci_high": self.ci_high}


@dataclass(frozen=True)
class TaskAssessment:
    """The one assessment of a task's evidence (see the module's docstring)."""

    evidence: Evidence
    surrogate: PairSurrogate
    fit_bounds: Bounds
    pairs: dict[Pair, PairScore]
    raw: Assessment | None  # the surface's assessment over the candidates (None: no candidate)
    problem: Invalid | None  # why there is no recommendation (no candidate inside the bounds)
    alternatives: tuple[PairScore, ...]
    gap: dict[str, float] | None  # recommended minus runner-up {mean, ci_low, ci_high}
    seed: int

    def score_at(self, pair: Pair) -> PairScore | None:
        return self.pairs.get((float(pair[0]), float(pair[1])))

    def require(self) -> Assessment:
        """The surface's assessment over the candidates (raises the :attr:`problem` when
        no candidate is left)."""
        if self.raw is None:
            assert self.problem is not None
            raise self.problem
        return self.raw

    @property
    def recommended(self) -> PairScore:
        """The recommended pair's score (raises the :attr:`problem` when there is none)."""
        b, t = self.require().recommended
        return self.pairs[(float(b), float(t))]

    @property
    def runner_up(self) -> PairScore | None:
        return self.alternatives[0] if self.alternatives else None

    @property
    def confidence(self) -> float | None:
        return None if self.raw is None else self.raw.confidence

    @property
    def delta(self) -> float | None:
        return None if self.raw is None else self.raw.delta

    @property
    def edge(self) -> list[EdgeNote]:
        return [] if self.raw is None else list(self.raw.edge)

    @property
    def flags(self) -> list[str]:
        return [] if self.raw is None else list(self.raw.flags)

    @property
    def confirmed(self) -> bool:
        """The recommended pair was recorded at least ``CONFIRM_EPISODES`` times."""
        return self.recommended.episodes >= CONFIRM_EPISODES

    @property
    def best_recorded(self) -> PairScore | None:
        """The best candidate recorded at least once (None: none is a candidate)."""
        recorded = [p for p in self.pairs.values() if p.candidate and p.episodes > 0]
        return max(recorded, key=lambda p: p.mean) if recorded else None

    @property
    def at_limits(self) -> list[tuple[str, str, int]]:
        """``(muscle, "lowest" | "highest", value)`` for each threshold of the recommended
        pair that sits on the clinician's bound."""
        rec = self.recommended
        out = []
        for muscle, v in (("biceps", rec.biceps_threshold), ("triceps", rec.triceps_threshold)):
            lo, hi = self.evidence.bounds[muscle]
            if v <= lo:
                out.append((muscle, "lowest", int(lo)))
            elif v >= hi:
                out.append((muscle, "highest", int(hi)))
        return out

    @property
    def flat_pairs(self) -> int:
        """Candidates at least as likely as not to be within delta of the best."""
        return sum(1 for p in self.pairs.values() if (p.p_within_delta or 0.0) >= 0.5)


def fit_box(clinical: Bounds, pairs: np.ndarray) -> Bounds:
    """The clinician's bounds widened to every recorded pair (recorded data always counts)."""
    from models.surrogate import Bounds

    if len(pairs) == 0:
        return clinical
    lo = np.floor(pairs.min(axis=0)).astype(int)
    hi = np.ceil(pairs.max(axis=0)).astype(int)
    b = clinical.as_array().astype(int)
    out = []
    for j in range(2):
        lo_j, hi_j = min(int(b[j, 0]), int(lo[j])), max(int(b[j, 1]), int(hi[j]))
        out.append((max(0, lo_j), min(100, max(hi_j, lo_j + 1))))
    return Bounds(biceps=out[0], triceps=out[1])


def _score(b: float, t: float, mean: float, sd: float, episodes: int, **kw: object) -> PairScore:
    return PairScore(
        biceps_threshold=float(b),
        triceps_threshold=float(t),
        mean=float(mean),
        ci_low=float(mean - Z95 * sd),
        ci_high=float(mean + Z95 * sd),
        sd=float(sd),
        episodes=int(episodes),
        **kw,  # type: ignore[arg-type]
    )


def _alternatives(rec: PairScore, candidates: list[PairScore]) -> tuple[PairScore, ...]:
    chosen = [rec.pair]
    out: list[PairScore] = []
    for p in sorted(candidates, key=lambda p: -p.mean):
        if len(out) >= ALTERNATIVES:
            break
        if all(
            math.hypot(p.biceps_threshold - c[0], p.triceps_threshold - c[1])
            >= ALTERNATIVE_MIN_DISTANCE - 1e-9
            for c in chosen
        ):
            chosen.append(p.pair)
            out.append(p)
    return tuple(out)


def assess_task(evidence: Evidence, *, seed: int = 0) -> TaskAssessment:
    """The assessment of ``evidence`` (cached by its fingerprint and ``seed``).

    A :class:`NoData` (column ``task``) when the task has no trainable episodes. When no
    candidate pair lies inside the bounds and the recorded range, the assessment still
    scores the recorded pairs and carries the :class:`Invalid` (column ``bounds``) that
    asking for its recommendation raises.
    """
    if evidence.n_episodes == 0:
        raise NoData(
            f"patient {evidence.patient_code} has no usable episodes of task "
            f"{evidence.task!r}: record some first",
            column="task",
        )
    key = evidence.fingerprint(int(seed))
    cached = _CACHE.get(key)
    if cached is not None:  # the same data: this request's evidence with the kept result
        return replace(cached, evidence=evidence)
    from models.comparisons import Comparisons
    from models.surrogate import (
        Bounds,
        assess,
        fit_surrogate,
        interval,
        recorded_lattice,
        with_comparisons,
    )

    try:
        clinical = Bounds.parse(evidence.bounds)
    except ValueError as exc:
        raise Invalid(str(exc), column="bounds") from exc
    pairs = evidence.pairs
    compared = Comparisons.of(evidence.preferences) if evidence.preferences else None
    box = fit_box(clinical, pairs if compared is None else np.vstack([pairs, compared.points()]))
    fit_key = replace(evidence, preferences=()).fingerprint("fit", box)
    fitted = _FITS.get(fit_key)
    if fitted is None:
        fitted = fit_surrogate(pairs, evidence.scores, box)
        _FITS.put(fit_key, fitted)
    surrogate = with_comparisons(fitted, compared)
    lattice = recorded_lattice(surrogate, to_bounds=True)
    inside = clinical.contains(lattice)
    lo, hi = pairs.min(axis=0), pairs.max(axis=0)
    usable = inside & np.all((lattice >= lo) & (lattice <= hi), axis=1)
    counts = evidence.counts
    scores: dict[Pair, PairScore] = {}
    raw: Assessment | None = None
    problem: Invalid | None = None
    if np.any(usable):
        raw = assess(surrogate, lattice[inside], min_delta=MIN_DELTA, seed=seed)
        for p in raw.pairs:
            key_p = (float(p.biceps_threshold), float(p.triceps_threshold))
            scores[key_p] = _score(
                *key_p,
                p.mean,
                p.sd,
                counts.get(key_p, 0),
                candidate=p.in_recorded_range,
                p_within_delta=p.p_within_delta,
            )
    else:
        problem = Invalid(
            f"no recorded pair of task {evidence.task!r} lies inside the bounds biceps "
            f"{evidence.bounds['biceps']}, triceps {evidence.bounds['triceps']}: widen the "
            "bounds or record inside them",
            column="bounds",
        )
    recorded = [p for p in counts if p not in scores]
    if recorded:
        mean, sd = surrogate.posterior(np.array(recorded, dtype=float))
        for pair, m, s in zip(recorded, mean, sd, strict=True):
            scores[pair] = _score(*pair, m, s, counts[pair], candidate=False, p_within_delta=None)
    alternatives: tuple[PairScore, ...] = ()
    gap = None
    if raw is not None:
        rec = scores[(float(raw.recommended[0]), float(raw.recommended[1]))]
        alternatives = _alternatives(rec, [p for p in scores.values() if p.candidate])
        if alternatives:
            f = surrogate.sample(
                np.array([rec.pair, alternatives[0].pair], dtype=float),
                n_samples=raw.n_samples,
                seed=seed,
            )
            gap = interval(f[:, 0] - f[:, 1]).as_dict()
    result = TaskAssessment(
        evidence=evidence,
        surrogate=surrogate,
        fit_bounds=box,
        pairs=scores,
        raw=raw,
        problem=problem,
        alternatives=alternatives,
        gap=gap,
        seed=int(seed),
    )
    _CACHE.put(key, replace(result, evidence=evidence.slim()))
    return result
