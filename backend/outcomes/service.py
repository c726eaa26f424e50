"""Outcomes: the use cases that write: ``refresh`` (recompute the rows of an older
``OUTCOMES_VERSION``, or missing: ``exotune serve`` and ``exotune db upgrade``) and the
clinicians' ratings (``rate_episode``, ``rate_pair``). Every function takes the database
session as the keyword-only ``db`` (``refresh`` takes the ``Database``: one transaction per batch).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import sessions
from backend.db import Database, EpisodeRow, OutcomeRow, PatientRow, RatingRow
from backend.errors import Invalid
from backend.outcomes.queries import require_recorded, stale_episode_ids
from backend.outcomes.store import store
from models.episode import Episode as DataEpisode

#: Episodes recomputed per transaction by ``refresh``.
REFRESH_BATCH = 200


def refresh(
    database: Database,
    *,
    batch: int = REFRESH_BATCH,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Recompute stale outcomes, ``batch`` episodes per transaction; how many were recomputed.

    Reads the episodes through ``sessions.load_episodes`` (the one loader, so annotation
    channels come along), one session at a time within a batch.
    """
    with database.session() as s:
        todo = stale_episode_ids(db=s)
    done = 0
    for lo in range(0, len(todo), batch):
        ids = todo[lo : lo + batch]
        with database.session() as s:
            by_session: dict[tuple[int, int], set[int]] = {}
            for ep_id, sid, pid in s.execute(
                select(EpisodeRow.id, EpisodeRow.session_id, EpisodeRow.patient_id).where(
                    EpisodeRow.id.in_(ids)
                )
            ):
                by_session.setdefault((pid, sid), set()).add(ep_id)
            episodes: list[DataEpisode] = []
            for (pid, sid), wanted in by_session.items():
                patient = s.get(PatientRow, pid)
                if patient is None:
                    continue
                episodes.extend(
                    e
                    for e in sessions.load_episodes(patient, db=s, session_ids=[sid])
                    if e.id in wanted
                )
            got = [int(e.id) for e in episodes]  # type: ignore[arg-type]
            s.query(OutcomeRow).filter(OutcomeRow.episode_id.in_(got)).delete(
                synchronize_session=False
            )
            store(got, episodes, db=s)
        done += len(ids)
        if progress is not None:
            progress(done, len(todo))
    return done


def rate_episode(
    episode: EpisodeRow,
    rating: int,
    note: str | None = None,
    *,
    db: Session,
    rated_by: str | None = None,
    rated_by_name: str | None = None,
) -> RatingRow:
    """Store a rating of one episode (its task and thresholds kept with it)."""
    return _store_rating(
        RatingRow(
            patient_id=episode.patient_id,
            episode_id=episode.id,
            task=episode.task,
            biceps_threshold=episode.biceps_threshold,
            triceps_threshold=episode.triceps_threshold,
        ),
        rating,
        note,
        db=db,
        rated_by=rated_by,
        rated_by_name=rated_by_name,
    )


def rate_pair(
    patient: PatientRow,
    task: str,
    biceps_threshold: float,
    triceps_threshold: float,
    rating: int,
    note: str | None = None,
    *,
    db: Session,
    rated_by: str | None = None,
    rated_by_name: str | None = None,
) -> RatingRow:
    """Store a rating of a threshold pair as a whole; 404 unless the patient recorded it."""
    require_recorded(patient, task, (biceps_threshold, triceps_threshold), db=db)
    return _store_rating(
        RatingRow(
            patient_id=patient.id,
            episode_id=None,
            task=task,
            biceps_threshold=float(biceps_threshold),
            triceps_threshold=float(triceps_threshold),
        ),
        rating,
        note,
        db=db,
        rated_by=rated_by,
        rated_by_name=rated_by_name,
    )


def _store_rating(
    row: RatingRow,
    rating: Any,
    note: str | None,
    *,
    db: Session,
    rated_by: str | None,
    rated_by_name: str | None,
) -> RatingRow:
    """``row`` (what is rated) with the rating, checked, and who gave it: stored."""
    row.rating = _valid_rating(rating)
    row.note = note
    row.rated_by = rated_by
    row.rated_by_name = rated_by_name
    db.add(row)
    db.flush()
    return row


def _valid_rating(rating: Any) -> int:
    """1 to 5, a whole number; a 422 naming ``rating`` otherwise (the schema checks it first)."""
    ok = (
        isinstance(rating, int | float)
        and not isinstance(rating, bool)
        and math.isfinite(rating)
        and float(rating).is_integer()
        and 1 <= rating <= 5
    )
    if not ok:
        raise Invalid(f"rating must be a whole number 1 to 5, not {rating!r}", column="rating")
    return int(rating)
