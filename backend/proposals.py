"""What to record next for one patient and task, and when to stop (``docs/design/outcomes.md``, "Proposals").

``proposals_for(patient, task, *, db, count, bounds, seed)`` is the use case
behind ``POST /patients/{id}/proposals`` and ``exotune propose``. The bounds
are those of the request, else the objective's for the task, else
``backend.recommendations.objective.DEFAULT_BOUNDS``. With no episodes of the task
yet the answer is a space-filling start. Otherwise ``best_so_far`` and the stop rule
rest on the task's one assessment (``backend.recommendations.assessment``: the same
evidence, surface and seed as the recommendation), so the card and the recommendation
never disagree; ``models.proposals.propose`` chooses the batch on that surface, every
pair inside the bounds.

Recorded episodes outside the bounds still count (the surface's fit box holds every
recorded pair); they are reported in ``episodes_outside_bounds``, and nothing outside
the bounds is proposed. The stop rule never fires on a pair recorded fewer than
``CONFIRM_EPISODES`` times: that pair is proposed first, to confirm it. Results are kept per evidence fingerprint, count and seed; at
most ``HEAVY_PER_PRINCIPAL`` computations run at once for one caller (a
:class:`~backend.errors.Busy` past it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from sqlalchemy.orm import Session

from backend.db import PatientRow
from backend.errors import Invalid
from backend.limits import heavy
from backend.lru import LRU
from backend.recommendations.answer import confirmation, pair_words
from backend.recommendations.assessment import PairScore, TaskAssessment, assess_task
from backend.recommendations.evidence import BoundsSource, Evidence, load_evidence
from backend.schemas import PROPOSAL_COUNT
from models.objective import MIN_DELTA

if TYPE_CHECKING:  # models.proposals and models.surrogate import torch: loaded on first use
    from models.proposals import Proposal, Proposals

_PROPOSED: LRU[Proposals] = LRU(32)


@dataclass(frozen=True)
class TaskProposals:
    """``Proposals`` for one patient and task, with where the bounds came from."""

    task: str
    result: Proposals
    bounds_source: BoundsSource
    episodes_outside_bounds: int  # recorded outside the bounds (in the fit, never proposed)
    objective: str  # the objective's preset name ("custom" for own weights)
    best: PairScore | None  # the assessment's recommended pair and its score
    confirmation: dict[str, Any] | None  # whether ``best`` can be set as it is
    compare: dict[str, Any] | None = None  # the comparison to ask the patient (comparison_for)

    def as_dict(self) -> dict[str, Any]:
        r = self.result
        best = self.best
        return {
            "task": self.task,
            "proposals": [
                {
                    "biceps_threshold": p.biceps_threshold,
                    "triceps_threshold": p.triceps_threshold,
                    "why": p.why,
                    "expected_improvement": p.expected_improvement,
                }
                for p in r.proposals
            ],
            "best_so_far": None
            if best is None
            else {
                "biceps_threshold": best.biceps_threshold,
                "triceps_threshold": best.triceps_threshold,
                "score": best.interval(),
            },
            "confirmation": self.confirmation,
            "compare": self.compare,
            "stop": r.stop,
            "stop_reason": r.stop_reason,
            "method": r.method,
            "messages": list(r.assessment.messages) if r.assessment is not None else [],
            "episodes_recorded": r.n_episodes,
            "episodes_outside_bounds": self.episodes_outside_bounds,
            "predicted_gap": r.max_expected_improvement,
            "expected_regret": r.expected_regret,
            "confidence": r.confidence,
            "delta": r.delta,
            "bounds": r.bounds.as_dict(),
            "bounds_source": self.bounds_source,
            "objective": self.objective,
            "seed": r.seed,
        }


def _why(p: Proposal, a: TaskAssessment) -> str:
    """Why a pair is proposed, in the clinic's words (the method's own reason is in
    ``method`` and the API's ``expected_improvement``)."""
    from models.proposals import START_WHY

    pair = (float(p.biceps_threshold), float(p.triceps_threshold))
    n = a.evidence.counts.get(pair, 0)
    recorded = "never recorded" if n == 0 else f"recorded {n} time{'s' if n != 1 else ''}"
    if p.why.startswith(START_WHY):
        return f"{recorded}; one of the first pairs, spread over the thresholds allowed"
    rec = a.recommended
    if pair == rec.pair:
        return f"the best pair so far ({recorded}): recording it again makes its estimate surer"
    mean, sd = (float(x[0]) for x in a.surrogate.posterior([pair]))
    lo, hi = a.evidence.pairs.min(axis=0), a.evidence.pairs.max(axis=0)
    beyond = not (lo[0] <= pair[0] <= hi[0] and lo[1] <= pair[1] <= hi[1])
    where = "; outside what was recorded, on purpose: a better pair may lie there" if beyond else ""
    if mean >= rec.mean:
        what = "expected to be at least as good as the best pair so far"
    elif rec.mean - mean < 2.0 * sd:
        what = "too little is known here yet: it may turn out better than the best pair so far"
    else:
        what = "unlikely to be better, but the least explored part of the range"
    return f"{recorded}; {what}{where}"


def _stop_words(result: Proposals, a: TaskAssessment) -> str:
    """The stop rule's verdict in the clinic's words, naming the pair to set."""
    from models.proposals import STOP_CONFIDENCE, STOP_REGRET

    rec = a.recommended
    n = rec.episodes
    where = f"{n} episode{'s' if n != 1 else ''} recorded there"
    conf = result.confidence or 0.0
    cost = result.expected_regret or 0.0
    if result.stop and conf >= STOP_CONFIDENCE:
        return (
            f"set {pair_words(rec.pair)} ({where}): it is {conf:.0%} sure to be as good as the "
            "best pair or within a small margin of it, so more recording is unlikely to change "
            "the answer"
        )
    if result.stop:
        return (
            f"set {pair_words(rec.pair)} ({where}): recording more is expected to gain less "
            f"than {STOP_REGRET:.0%} of the difference between the best pair and a middling one"
        )
    return (
        f"more recording may still find a better pair than {pair_words(rec.pair)}: it is "
        f"{conf:.0%} sure to be as good as the best (stop at {STOP_CONFIDENCE:.0%}), and more "
        f"recording could still gain {cost:.0%} of the difference between the best pair and a "
        f"middling one (stop below {STOP_REGRET:.0%})"
    )


def _worded(result: Proposals, a: TaskAssessment) -> Proposals:
    """The batch and the stop rule with the pair to set in view, in the clinic's words:
    never "stop" on a pair recorded fewer than ``CONFIRM_EPISODES`` times (it is proposed
    first instead), and a stop message that names the pair and the episodes behind it."""
    from models.proposals import Proposal

    batch = [replace(p, why=_why(p, a)) for p in result.proposals]
    if a.confirmed:
        return replace(result, proposals=batch, stop_reason=_stop_words(result, a))
    rec = a.recommended
    n = rec.episodes
    pair = (int(rec.biceps_threshold), int(rec.triceps_threshold))
    why = (
        f"to confirm the best pair so far ({n} episode{'s' if n != 1 else ''} recorded "
        "there): record it before setting it"
    )
    others = [p for p in batch if (p.biceps_threshold, p.triceps_threshold) != pair]
    return replace(
        result,
        proposals=[Proposal(pair[0], pair[1], why, None), *others][: len(batch)],
        stop=False,
        stop_reason=confirmation(a)["message"].removeprefix("to confirm: "),
    )


def proposals_on(
    evidence: Evidence, *, count: int = PROPOSAL_COUNT, seed: int = 0
) -> tuple[Proposals, TaskAssessment | None]:
    """The proposals and stop rule on ``evidence`` with the assessment they rest on (None
    before any episode); kept per evidence fingerprint, count and seed.

    :class:`~backend.errors.Invalid` naming ``count`` out of range, or ``bounds`` when no
    recorded pair lies inside them. Not counted against a caller's share: the callers
    (:func:`proposals_for`, ``backend.rounds``) hold it.
    """
    from models.proposals import propose
    from models.surrogate import Bounds

    bnd = Bounds.parse(evidence.bounds)
    # A pure function of the evidence (the scored pairs carry the data, ratings and
    # objective; the bounds), the count and the seed, as the assessment it rests on:
    # kept for the next view of the same data (the task view asks on every visit).
    key = evidence.fingerprint("proposals", count, seed)
    result = _PROPOSED.get(key)
    assessment = None
    if evidence.n_episodes:
        assessment = assess_task(evidence, seed=seed)  # cached with the result
    if result is None:
        surrogate = raw = None
        if assessment is not None:
            surrogate, raw = assessment.surrogate, assessment.require()
        try:
            result = propose(
                evidence.pairs,
                evidence.scores,
                bnd,
                count,
                seed,
                min_delta=MIN_DELTA,
                surrogate=surrogate,
                assessment=raw,
            )
        except ValueError as exc:  # count out of range (the schema checks it first)
            raise Invalid(str(exc), column="count") from exc
        if assessment is not None:
            result = _worded(result, assessment)
        _PROPOSED.put(key, result)
    return result, assessment


def comparison_for(a: TaskAssessment) -> dict[str, Any] | None:
    """Which two recorded pairs to ask the patient about, or None (ADR 0026).

    Among the recorded pairs inside the bounds, the best ``COMPARE_AMONG`` by the surface,
    the two that EUBO picks (``models.comparisons.question``): the comparison whose
    answer most raises the value expected of the better of the two, asked only while the
    surface cannot order them (``COMPARE_UNSURE``), and a pair not compared yet first.
    """
    import numpy as np

    from models.comparisons import COMPARE_AMONG, question
    from models.surrogate import DEFAULT_SAMPLES

    recorded = sorted(
        (p for p in a.pairs.values() if p.candidate and p.episodes > 0), key=lambda p: -p.mean
    )[:COMPARE_AMONG]
    if len(recorded) < 2:
        return None
    pts = np.array([p.pair for p in recorded], dtype=float)
    samples = a.surrogate.sample(pts, n_samples=DEFAULT_SAMPLES, seed=a.seed)
    asked = {frozenset({p.better, p.worse}) for p in a.evidence.preferences}
    q = question(samples, pts, asked)
    if q is None:
        return None
    return {
        "a": list(q.a),
        "b": list(q.b),
        "why": (
            f"the data cannot yet tell which of {pair_words(q.a)} and {pair_words(q.b)} is "
            f"better (chance the second is: {q.p_b_better:.0%}): which felt better to the "
            "patient decides between the best pairs recorded"
        ),
    }


def proposals_for(
    patient: PatientRow,
    task: str,
    *,
    db: Session,
    count: int = PROPOSAL_COUNT,
    bounds: Any = None,
    seed: int = 0,
    principal: str | None = None,
) -> TaskProposals:
    """The next ``count`` pairs of ``task`` to record for ``patient``, the best so far, and whether to stop.

    :class:`~backend.errors.Invalid` naming the field for bad bounds or count;
    :class:`~backend.errors.Busy` when ``principal`` already has its share of proposals
    being computed.
    """
    from models.surrogate import Bounds

    # the caller's share is checked before anything is read: a refusal costs nothing, and
    # reading a large patient's evidence is itself work
    with heavy(principal, "proposals"):
        evidence = load_evidence(patient, task, db=db, bounds=bounds)
        result, assessment = proposals_on(evidence, count=count, seed=seed)
    bnd = Bounds.parse(evidence.bounds)
    return TaskProposals(
        task=task,
        result=result,
        bounds_source=evidence.bounds_source,
        episodes_outside_bounds=int((~bnd.contains(evidence.pairs)).sum())
        if evidence.n_episodes
        else 0,
        objective=evidence.objective.preset,
        best=assessment.recommended if assessment is not None else None,
        confirmation=confirmation(assessment) if assessment is not None else None,
        compare=comparison_for(assessment) if assessment is not None else None,
    )
