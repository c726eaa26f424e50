"""The rounds of a task's fitting so far, replayed from stored data (ADR 0023).

A **round** is the sessions of a task uploaded together: the task's sessions (those with
trainable episodes of it) in upload order, a new round starting wherever an upload comes
more than ``gap_s`` seconds (``Settings.round_gap_s``) after the one before it. Recording a
pair takes longer than that (two 40 s episodes), uploading a round's files much less.

For each round, :func:`rounds_for` replays the task's assessment and stop rule on the
evidence as it stood after the round (``Evidence.upto``: the episodes uploaded until
then, scored as now) through ``backend.proposals.proposals_on``, the code path of the
"Next to record" card, with the card's default count and seed: the last round's entry is
the card's answer, and earlier rounds' are the answers the card gave then (kept by the
evidence's fingerprint, so a fitting in progress replays from what was computed).
"""

from __future__ import annotations

import datetime as dt
from collections import Counter
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from backend import sessions
from backend.db import PatientRow
from backend.errors import Invalid
from backend.limits import heavy
from backend.proposals import proposals_on
from backend.recommendations.assessment import TaskAssessment
from backend.recommendations.evidence import load_evidence
from backend.schemas import PROPOSAL_COUNT


@dataclass(frozen=True)
class Round:
    """One round: what it recorded and the stop rule's state after it."""

    number: int  # from 1
    started_at: dt.datetime  # its first upload
    ended_at: dt.datetime  # its last upload
    sessions: int
    episodes: int  # trainable episodes it added
    episodes_total: int  # trainable episodes after it
    pairs: tuple[tuple[float, float, int], ...]  # (biceps, triceps, episodes) it recorded
    best: dict[str, Any] | None  # the best so far after it, as the card says it
    stop: bool
    stop_reason: str
    expected_regret: float | None  # what more recording could still gain (the stop rule's)
    confidence: float | None

    def as_dict(self) -> dict[str, Any]:
        return {
            "round": self.number,
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "sessions": self.sessions,
            "episodes": self.episodes,
            "episodes_total": self.episodes_total,
            "pairs": [
                {"biceps_threshold": b, "triceps_threshold": t, "episodes": n}
                for b, t, n in self.pairs
            ],
            "best_so_far": self.best,
            "stop": self.stop,
            "stop_reason": self.stop_reason,
            "expected_regret": self.expected_regret,
            "confidence": self.confidence,
        }


def split_rounds(
    uploads: list[tuple[int, dt.datetime]], gap_s: float
) -> list[list[tuple[int, dt.datetime]]]:
    """``(session id, upload time)`` in upload order (by id) cut into rounds: a new round
    wherever an upload comes more than ``gap_s`` seconds after the one before it."""
    if gap_s <= 0:
        raise Invalid(f"the round gap must be positive, got {gap_s:g} s", column="gap_s")
    out: list[list[tuple[int, dt.datetime]]] = []
    last: dt.datetime | None = None
    for sid, at in sorted(uploads):
        if last is None or (at - last).total_seconds() > gap_s:
            out.append([])
        out[-1].append((sid, at))
        last = at if last is None else max(last, at)  # an upload stored out of order
    return out


def _best(assessment: TaskAssessment) -> dict[str, Any]:
    rec = assessment.recommended
    return {
        "biceps_threshold": rec.biceps_threshold,
        "triceps_threshold": rec.triceps_threshold,
        "score": rec.interval(),
        "episodes": rec.episodes,
        "confirmed": assessment.confirmed,
    }


def rounds_for(
    patient: PatientRow,
    task: str,
    *,
    db: Session,
    gap_s: float,
    principal: str | None = None,
) -> list[Round]:
    """The rounds of ``task`` for ``patient`` so far, oldest first (none before any
    episode). :class:`~backend.errors.Busy` when ``principal`` already has its share of
    proposals being computed (each round is one); a round whose evidence has no recorded
    pair inside today's bounds has no best pair, and says so in ``stop_reason``."""
    with heavy(principal, "proposals"):
        evidence = load_evidence(patient, task, db=db)
        session_ids = [o.session_id for o in evidence.outcomes]
        times = sessions.upload_times(patient, session_ids, db=db)
        per_session = Counter(session_ids)
        out: list[Round] = []
        n = 0
        groups = split_rounds(list(times.items()), gap_s)
        for number, group in enumerate(groups, 1):
            ids = {sid for sid, _ in group}
            added = sum(per_session[sid] for sid in ids)
            # the outcomes are in upload order and a round's sessions follow one another
            recorded = Counter(o.pair for o in evidence.outcomes[n : n + added])
            n += added
            try:
                # a preference recorded before the next round's first upload belongs to this one
                until = groups[number][0][1] if number < len(groups) else None
                result, assessment = proposals_on(evidence.upto(n, until), count=PROPOSAL_COUNT)
                assert assessment is not None  # the round added episodes
                best, stop, reason = _best(assessment), result.stop, result.stop_reason
                regret, conf = result.expected_regret, result.confidence
            except Invalid as exc:
                if exc.column != "bounds":
                    raise
                best, stop, reason, regret, conf = None, False, str(exc), None, None
            out.append(
                Round(
                    number=number,
                    started_at=group[0][1],
                    ended_at=group[-1][1],
                    sessions=len(group),
                    episodes=added,
                    episodes_total=n,
                    pairs=tuple((b, t, c) for (b, t), c in recorded.items()),
                    best=best,
                    stop=stop,
                    stop_reason=reason,
                    expected_regret=regret,
                    confidence=conf,
                )
            )
    return out
