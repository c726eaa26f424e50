"""Sessions: the upload use case (``import_session``: hash once, the duplicate checks by file and
by recording, ingest, store in one savepoint with the outcome metrics) and deleting a session.
Every function takes the database session as the keyword-only ``db``.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from concurrent.futures import ThreadPoolExecutor

from sqlalchemy import delete, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.db import (
    SERIES_FIELDS,
    EpisodeRow,
    EpisodeSeriesRow,
    PatientRow,
    SessionRow,
    encode_array,
    encode_channels,
    insert_session_file,
)
from backend.errors import not_found
from backend.ingest import UploadMeta, ingest
from backend.ingest.recording import recording_sha256
from backend.ingest.types import IngestResult
from backend.outcomes import store as outcome_store
from backend.rows import is_foreign_key_violation


def find_duplicate(
    patient: PatientRow, sha256: str, *, db: Session, content_sha256: str | None = None
) -> SessionRow | None:
    """The patient's session of the same file (``sha256``) or, when given, of the same
    recording (``content_sha256``: ``backend.ingest.recording``, ADR 0018)."""
    same = SessionRow.sha256 == sha256
    if content_sha256 is not None:
        same = same | (SessionRow.content_sha256 == content_sha256)
    return db.scalar(
        select(SessionRow)
        .where(SessionRow.patient_id == patient.id, same)
        .order_by(SessionRow.id)
        .limit(1)
    )


#: threads that compute alongside an upload's own (``store_session``)
_HELPERS = ThreadPoolExecutor(max_workers=2, thread_name_prefix="exotune-upload")


def store_session(
    patient: PatientRow,
    result: IngestResult,
    raw: bytes,
    *,
    db: Session,
    task: str | None = None,
    recorded_at: dt.date | None = None,
    device_side: str | None = None,
    file_name: str | None = None,
    notes: str | None = None,
) -> SessionRow:
    """Store a validated upload: session, raw file, episodes, series and their outcomes
    (``backend.outcomes.store``), all in the caller's transaction."""
    s = SessionRow(
        patient_id=patient.id,
        task=task,
        recorded_at=recorded_at,
        device_side=device_side,
        file_name=file_name,
        file_size=result.size,
        sha256=result.sha256,
        content_sha256=result.content_sha256 or recording_sha256(result.episodes),
        format=result.format,
        warnings=[w.as_dict() for w in result.warnings],
        notes=notes,
    )
    db.add(s)
    try:
        db.flush()
    except IntegrityError as exc:
        # the session's one foreign key: the patient was deleted since it was read
        if is_foreign_key_violation(exc):
            raise not_found("patient", patient.id) from None
        raise
    insert_session_file(db, s.id, raw)
    # The outcome metrics are computed in a thread while the rows below are written (numpy
    # and the database driver release the GIL for their heavy parts).
    outcome_rows = _HELPERS.submit(outcome_store.serialised_rows, result.episodes)
    # Core bulk INSERTs: a 1,000-episode upload is a few statements, not 2,000 ORM objects,
    # and the ids come back in one SELECT (INSERT ... RETURNING in parameter order was one
    # statement per row on SQLite); see docs/benchmarks.md, upload of a 1M-row file.
    conn = db.connection()
    conn.execute(
        insert(EpisodeRow),
        [
            {
                "session_id": s.id,
                "patient_id": patient.id,
                "index": e.index,
                "task": e.task,
                "biceps_threshold": e.biceps_threshold,
                "triceps_threshold": e.triceps_threshold,
                "biceps_gain": e.biceps_gain,
                "triceps_gain": e.triceps_gain,
                "samples": e.samples,
                "duration_s": e.duration_s,
                "sample_rate_hz": e.sample_rate_hz,
                "first_row": e.first_row,
                "flags": list(e.flags),
            }
            for e in result.episodes
        ],
    )
    episode_ids = db.scalars(
        select(EpisodeRow.id).where(EpisodeRow.session_id == s.id).order_by(EpisodeRow.index)
    ).all()
    conn.execute(
        insert(EpisodeSeriesRow),
        [
            {
                "episode_id": ep_id,
                **{f: encode_array(getattr(e, f)) for f in SERIES_FIELDS},
                "channels": encode_channels(e.channels),
            }
            for ep_id, e in zip(episode_ids, result.episodes, strict=True)
        ],
    )
    # all episodes of the file in one call
    outcome_store.store(episode_ids, result.episodes, db=db, rows=outcome_rows.result())
    db.flush()
    return s


def import_session(
    patient: PatientRow,
    file_name: str | None,
    content: bytes,
    meta: UploadMeta,
    *,
    db: Session,
    recorded_at: dt.date | None = None,
    device_side: str | None = None,
    notes: str | None = None,
    sha256: str | None = None,
) -> tuple[SessionRow, bool]:
    """The one upload use case: ``(session, duplicate)``.

    The file is hashed once (``sha256``: its hex digest, when the caller hashed it as
    it arrived); a file the patient already has is not parsed again
    and its session comes back with ``duplicate=True``. Otherwise it is ingested
    (``IngestError`` lists every problem, nothing is stored); a recording the patient
    already has from another file (the same episodes: ``result.content_sha256``, ADR
    0018) is not stored again either, its session comes back with ``duplicate=True``.
    Else it is stored in a savepoint, so a concurrent upload of the same file or
    recording that wins leaves no trace.
    """
    sha = sha256 or hashlib.sha256(content).hexdigest()
    existing = find_duplicate(patient, sha, db=db)
    if existing is not None:
        return existing, True
    result = ingest(content, meta, sha256=sha)
    existing = find_duplicate(patient, sha, db=db, content_sha256=result.content_sha256)
    if existing is not None:
        return existing, True
    try:
        with db.begin_nested():
            s = store_session(
                patient,
                result,
                content,
                db=db,
                task=meta.task,
                recorded_at=recorded_at,
                device_side=device_side,
                file_name=file_name,
                notes=notes,
            )
        return s, False
    except IntegrityError:  # the same file or recording, uploaded concurrently, won
        existing = find_duplicate(patient, sha, db=db, content_sha256=result.content_sha256)
        if existing is None:
            raise
        return existing, True


def delete_session(s: SessionRow, *, db: Session) -> None:
    # One statement: the database cascades to episodes, series and the raw file
    # (the ORM cascade would first load every series blob).
    db.execute(delete(SessionRow).where(SessionRow.id == s.id))
    db.expunge(s)
