"""What to record next for one patient and task, and when to stop (spec: docs/design/outcomes.md, "Proposals").

``proposals_for(patient, task, *, db, count, bounds, seed)`` is the use case
behind ``POST /patients/{id}/proposals`` and ``exotune propose``. The bounds
are those of the request, else the objective's for the task, else
``backend.recommend.DEFAULT_BOUNDS``. With no episodes of the task yet the
answer is a space-filling start. Otherwise ``best_so_far`` and the stop rule
rest on the recommendation's own estimate (``backend.recommend.estimate``,
same objective, episodes, bounds and seed) and its surrogate, so the card and
the recommendation never disagree; ``models.proposals.propose`` chooses the
batch on that surrogate, every pair inside the bounds.

Recorded episodes outside the bounds still count (the estimate's fit box
holds every recorded pair, ``backend.recommend``); they are reported in
``episodes_outside_bounds``, and nothing outside the bounds is proposed.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from sqlalchemy.orm import Session

from backend.db import Patient
from backend.errors import ApiError
from backend.lru import LRU
from backend.recommend import (
    DEFAULT_BOUNDS,
    check_bounds,
    estimate,
    objective_of,
    scored_episodes,
)
from backend.recommend import _fit_bounds as fit_box
from models.objective import MIN_DELTA

if TYPE_CHECKING:  # models.proposals and models.surrogate import torch: loaded on first use
    from models.proposals import Proposals

BoundsSource = Literal["request", "objective", "default"]
_PROPOSED: LRU[Proposals] = LRU(32)


@dataclass(frozen=True)
class TaskProposals:
    """``Proposals`` for one patient and task, with where the bounds came from."""

    task: str
    result: Proposals
    bounds_source: BoundsSource
    episodes_outside_bounds: int  # recorded outside the bounds (in the fit, never proposed)
    objective: str  # the objective's preset name ("custom" for own weights)

    def as_dict(self) -> dict[str, Any]:
        r = self.result
        best = r.best_so_far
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
                "score": best.score.as_dict(),
            },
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


def proposals_for(
    patient: Patient,
    task: str,
    *,
    db: Session,
    count: int = 4,
    bounds: Any = None,
    seed: int = 0,
) -> TaskProposals:
    """The next ``count`` pairs of ``task`` to record for ``patient``, the best so far, and whether to stop.

    422 naming the field for bad bounds or count.
    """
    objective, stored = objective_of(patient, task, db=db)
    if bounds is not None:
        clinical, source = check_bounds(bounds), "request"
    elif stored is not None:
        clinical, source = stored, "objective"
    else:
        clinical, source = DEFAULT_BOUNDS, "default"
    from models.proposals import propose
    from models.surrogate import Bounds

    bnd = Bounds.parse(clinical)
    pairs, scores, _ids = scored_episodes(patient, task, db=db, objective=objective)
    # A pure function of the scored pairs (which carry the data, ratings and objective),
    # the bounds, the count and the seed, as the estimate it rests on: kept for the next
    # view of the same data (the task view asks for it on every visit).
    key = hashlib.sha256(
        b"|".join(
            [
                np.asarray(pairs, dtype=np.float64).tobytes(),
                np.asarray(scores, dtype=np.float64).tobytes(),
                repr((bnd.as_dict(), count, seed, MIN_DELTA)).encode(),
            ]
        )
    ).hexdigest()
    result = _PROPOSED.get(key)
    if result is None:
        surrogate = assessment = None
        if len(scores):
            from models.surrogate import fit_surrogate

            assessment = estimate(
                patient, task, db=db, objective=objective, bounds=clinical, seed=seed
            )
            # the estimate's surrogate: the same episodes in the same fit box (deterministic)
            surrogate = fit_surrogate(pairs, scores, fit_box(bnd, pairs))
        try:
            result = propose(
                pairs,
                scores,
                bnd,
                count,
                seed,
                min_delta=MIN_DELTA,
                surrogate=surrogate,
                assessment=assessment,
            )
        except ValueError as exc:  # count out of range (the schema checks it first)
            raise ApiError(422, "invalid", str(exc), column="count") from exc
        _PROPOSED.put(key, result)
    return TaskProposals(
        task=task,
        result=result,
        bounds_source=source,  # type: ignore[arg-type]
        episodes_outside_bounds=int((~bnd.contains(pairs)).sum()) if len(scores) else 0,
        objective=objective.preset,
    )
