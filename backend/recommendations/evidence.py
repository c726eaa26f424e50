"""The evidence of one patient's task, read once per request: the one value every
assessment, card, heatmap, proposal, report and export of the task is computed from.

:func:`load_evidence` reads the task's trainable episodes' stored outcomes with the
ratings that apply to each, the patient's objective (or the one asked for) and the
threshold bounds (the request's, else the stored objective's, else the defaults), and
scores every episode, and the task's preferences (what the patient felt of two pairs,
``backend.preferences``). Nothing downstream reads the database again for them.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from sqlalchemy.orm import Session

from backend.db import PatientRow
from backend.outcomes.queries import StoredOutcome, episode_outcomes_of
from backend.preferences import Preference, preferences_of
from backend.recommendations.objective import DEFAULT_BOUNDS, check_bounds, objective_of
from models.objective import MIN_DELTA, Objective

BoundsSource = Literal["request", "objective", "default"]
Pair = tuple[float, float]


@dataclass(frozen=True)
class Evidence:
    """What one task's assessment is computed from (immutable; the fingerprint names it)."""

    patient_id: int
    patient_code: str
    task: str
    outcomes: tuple[StoredOutcome, ...]  # the trainable episodes, in upload order
    objective: Objective
    objective_stored: bool
    objective_updated_at: dt.datetime | None
    bounds: dict[str, list[int]]
    bounds_source: BoundsSource
    pairs: np.ndarray = field(repr=False)  # [n, 2] each episode's (biceps, triceps)
    scores: np.ndarray = field(repr=False)  # [n] each episode's score by the objective
    preferences: tuple[Preference, ...] = ()  # the task's, in the order recorded

    @property
    def n_episodes(self) -> int:
        return len(self.scores)

    @cached_property
    def counts(self) -> Mapping[Pair, int]:
        """Episodes per recorded (biceps, triceps) pair, in the order first recorded.

        Counted once per evidence (read-only): the assessment, the answer's words and each
        proposal's reason ask for it, and a large patient has tens of thousands of episodes.
        """
        return MappingProxyType(dict(Counter(map(tuple, self.pairs.tolist()))))

    def slim(self) -> Evidence:
        """The same evidence without the episodes' outcome metrics (what a cached assessment
        keeps: a large patient's outcomes are tens of MiB, and every answer that reads
        them gets the evidence of its own request)."""
        return replace(self, outcomes=())

    def upto(self, n: int, before: dt.datetime | None = None) -> Evidence:
        """The evidence as it stood after its first ``n`` episodes (upload order), scored as
        now (today's objective, ratings and bounds), with the preferences recorded
        ``before`` (all when None): what ``backend.rounds`` replays."""
        prefs = self.preferences
        if before is not None:
            prefs = tuple(p for p in prefs if p.recorded_at is None or p.recorded_at < before)
        return replace(
            self,
            outcomes=self.outcomes[:n],
            pairs=self.pairs[:n],
            scores=self.scores[:n],
            preferences=prefs,
        )

    def at(self, pair: Pair) -> list[StoredOutcome]:
        """The episodes recorded at ``pair``."""
        return [o for o in self.outcomes if o.pair == (float(pair[0]), float(pair[1]))]

    def fingerprint(self, *extra: Any) -> str:  # noqa: ANN401
        """A digest of everything an assessment of this evidence depends on (the scores
        carry the outcomes, ratings and objective; the preferences), plus ``extra``."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.pairs, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(self.scores, dtype=np.float64).tobytes())
        h.update(repr((self.bounds, MIN_DELTA, self.preferences, extra)).encode())
        return h.hexdigest()


def load_evidence(
    patient: PatientRow,
    task: str,
    *,
    db: Session,
    objective: Objective | None = None,
    bounds: Mapping[str, Any] | None = None,
) -> Evidence:
    """The task's evidence: stored outcomes and ratings, objective and bounds, read once.

    ``objective`` / ``bounds`` replace the stored ones (a what-if); bad ``bounds`` are an
    :class:`~backend.errors.Invalid` naming the bound; a stored objective that cannot be
    used is a :class:`~backend.errors.Conflict` naming it.
    """
    stored_objective, stored_bounds, row = objective_of(patient, task, db=db)
    if bounds is not None:
        chosen, source = check_bounds(bounds), "request"
    elif stored_bounds is not None:
        chosen, source = stored_bounds, "objective"
    else:
        chosen, source = {k: list(v) for k, v in DEFAULT_BOUNDS.items()}, "default"
    used = objective or stored_objective
    outs = tuple(episode_outcomes_of(patient, task, db=db, trainable_only=True))
    scores = np.asarray(
        used.scores([o.metrics for o in outs], [o.ratings for o in outs]), dtype=float
    ).reshape(-1)
    pairs = np.array([o.pair for o in outs], dtype=float).reshape(-1, 2)
    updated = row.updated_at if row is not None else None
    if updated is not None and updated.tzinfo is None:
        updated = updated.replace(tzinfo=dt.UTC)
    return Evidence(
        patient_id=patient.id,
        patient_code=patient.code,
        task=task,
        outcomes=outs,
        objective=used,
        objective_stored=row is not None,
        objective_updated_at=updated,
        bounds=chosen,
        bounds_source=source,  # type: ignore[arg-type]
        pairs=pairs,
        scores=scores,
        preferences=preferences_of(patient, task, db=db),
    )
