"""Use cases on patients, sessions and episodes. Routes stay thin and call these.

Every function takes the database session as the keyword-only ``db``.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

import orjson
from sqlalchemy import Select, Text, cast, delete, func, insert, select, tuple_
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload

from backend import outcome_store
from backend.db import (
    SERIES_FIELDS,
    Episode,
    EpisodeOutcome,
    EpisodeSeries,
    Patient,
    SessionFile,
    SessionRecord,
    decode_array,
    decode_channels,
    encode_array,
    encode_channels,
    insert_session_file,
)
from backend.errors import Conflict, not_found
from backend.ingest import UploadMeta, ingest
from backend.ingest.recording import recording_sha256
from backend.ingest.types import IngestResult
from backend.labels import code_skeleton, first_difference, normal_code
from backend.schemas import SessionOut
from backend.training.cancel import cancel_patient_jobs
from models.episode import Episode as DataEpisode


def page(
    stmt: Select, *order_by: Any, db: Session, limit: int, offset: int
) -> tuple[list[Any], int]:
    """One page of ``stmt``'s rows in ``order_by`` order, and how many rows there are in all."""
    total = db.scalar(select(func.count()).select_from(stmt.order_by(None).subquery())) or 0
    rows = db.scalars(stmt.order_by(*order_by).limit(limit).offset(offset)).all()
    return list(rows), total


# --- patients ------------------------------------------------------------------------------


T = TypeVar("T")


def get_or_404(table: type[T], ident: int, what: str, *, db: Session) -> T:
    """The row of ``table`` with primary key ``ident``, or a 404 naming ``what``."""
    row = db.get(table, ident)
    if row is None:
        raise not_found(what, ident)
    return row


def get_patient(patient_id: int, *, db: Session) -> Patient:
    """The patient, or a 404."""
    return get_or_404(Patient, patient_id, "patient", db=db)


def _visible(stmt: Select, db: Session) -> Select:
    """``stmt`` on patients narrowed to those the request's principal may see (if bound)."""
    visible = db.info.get("visible_patients")
    return stmt if visible is None else stmt.where(Patient.id.in_(visible))


def get_patient_by_code(code: str, *, db: Session) -> Patient | None:
    """The patient with ``code`` among those the caller sees; 409 if several have it.

    Codes are unique among the patients one user sees, not in the whole database
    (ADR 0004): an operator (CLI) sees them all and may meet two.
    """
    code = normal_code(code)
    rows = db.scalars(_visible(select(Patient).where(Patient.code == code), db)).all()
    if len(rows) > 1:
        ids = ", ".join(str(p.id) for p in rows)
        raise Conflict(
            f"several patients have the code {code!r} (ids {ids}); rename all but one first",
            column="code",
            code="ambiguous",
        )
    return rows[0] if rows else None


def _refuse_taken_code(code: str, *, db: Session, renaming: int | None = None) -> None:
    """409 when a patient the caller can see has ``code`` or a code that looks like it.

    Look-alike codes (``P-A`` in Latin, Cyrillic or Greek letters; ``O`` for ``0``)
    share their UTS #39 skeleton (``backend.labels.code_skeleton``): one indexed
    query on ``patient.code_skeleton`` finds them (ADR 0016). ``renaming`` is the
    patient being renamed, which may take a look-alike of its own code. A code only
    patients the caller cannot see have is free: refusing it would tell the caller
    that they exist (ADR 0004).
    """
    stmt = select(Patient.id, Patient.code).where(Patient.code_skeleton == code_skeleton(code))
    if renaming is not None:
        stmt = stmt.where(Patient.id != renaming)
    twins = db.execute(_visible(stmt, db).order_by(Patient.id).limit(10)).all()
    if not twins:
        return
    if any(t.code == code for t in twins):
        raise Conflict(f"a patient with code {code!r} already exists", column="code")
    twin = twins[0]
    raise Conflict(
        f"the code {code!r} looks like the code {twin.code!r} of patient {twin.id} "
        f"({first_difference(code, twin.code)}); choose a code that cannot be mistaken for it",
        column="code",
        code="confusable",
    )


def get_all_patients(
    *, db: Session, limit: int = 50, offset: int = 0, q: str | None = None, visible_to=None
) -> tuple[list[Patient], int]:
    """Patients by code; only those in ``visible_to`` (ids or a subquery) when given.

    By default the filter is the one the request's guard put on the session
    (``backend.auth.access``): a clinician or viewer lists only their patients.
    """
    stmt = select(Patient)
    visible = visible_to if visible_to is not None else db.info.get("visible_patients")
    if visible is not None:
        stmt = stmt.where(Patient.id.in_(visible))
    if q:
        stmt = stmt.where(Patient.code.contains(normal_code(q), autoescape=True))
    return page(stmt, Patient.code, db=db, limit=limit, offset=offset)


def create_patient(code: str, notes: str | None = None, *, db: Session) -> Patient:
    """A new patient; 409 when a patient the caller can see has the code or a look-alike.

    The code is kept in NFC (``backend.labels.normal_code``), whoever calls.
    """
    code = normal_code(code)
    _refuse_taken_code(code, db=db)
    p = Patient(code=code, notes=notes)
    db.add(p)
    db.flush()
    return p


def update_patient(
    p: Patient, *, db: Session, code: str | None = None, notes: str | None = None, fields: set[str]
) -> Patient:
    if "code" in fields and code is not None and normal_code(code) != p.code:
        code = normal_code(code)
        _refuse_taken_code(code, db=db, renaming=p.id)
        p.code = code
    if "notes" in fields:
        p.notes = notes
    db.flush()
    return p


def delete_patient(p: Patient, *, db: Session) -> None:
    """Delete the patient and everything of theirs; their training jobs are cancelled first."""
    cancel_patient_jobs(p, db=db)
    db.delete(p)
    db.flush()


@dataclass(frozen=True)
class PatientStats:
    sessions: int
    episodes: int
    tasks: list[str]


def patient_stats(patient_ids: Sequence[int], *, db: Session) -> dict[int, PatientStats]:
    """Session and episode counts and task names, for many patients in two queries."""
    sess = dict(
        db.execute(
            select(SessionRecord.patient_id, func.count())
            .where(SessionRecord.patient_id.in_(patient_ids))
            .group_by(SessionRecord.patient_id)
        ).all()
    )
    eps: dict[int, int] = {}
    tasks: dict[int, list[str]] = {}
    for pid, task, n in db.execute(
        select(Episode.patient_id, Episode.task, func.count())
        .where(Episode.patient_id.in_(patient_ids))
        .group_by(Episode.patient_id, Episode.task)
    ).all():
        eps[pid] = eps.get(pid, 0) + n
        tasks.setdefault(pid, []).append(task)
    return {
        pid: PatientStats(sess.get(pid, 0), eps.get(pid, 0), sorted(tasks.get(pid, [])))
        for pid in patient_ids
    }


def is_foreign_key_violation(exc: IntegrityError) -> bool:
    """Whether the database refused a row because the row it refers to is gone."""
    orig = exc.orig
    return (
        getattr(orig, "sqlstate", None) == "23503"  # PostgreSQL foreign_key_violation
        or getattr(orig, "sqlite_errorname", None) == "SQLITE_CONSTRAINT_FOREIGNKEY"
    )


# --- sessions --------------------------------------------------------------------------------


def find_duplicate(
    patient: Patient, sha256: str, *, db: Session, content_sha256: str | None = None
) -> SessionRecord | None:
    """The patient's session of the same file (``sha256``) or, when given, of the same
    recording (``content_sha256``: ``backend.ingest.recording``, ADR 0018)."""
    same = SessionRecord.sha256 == sha256
    if content_sha256 is not None:
        same = same | (SessionRecord.content_sha256 == content_sha256)
    return db.scalar(
        select(SessionRecord)
        .where(SessionRecord.patient_id == patient.id, same)
        .order_by(SessionRecord.id)
        .limit(1)
    )


#: threads that compute alongside an upload's own (``store_session``)
_HELPERS = ThreadPoolExecutor(max_workers=2, thread_name_prefix="exotune-upload")


def store_session(
    patient: Patient,
    result: IngestResult,
    raw: bytes,
    *,
    db: Session,
    task: str | None = None,
    recorded_at: dt.date | None = None,
    device_side: str | None = None,
    file_name: str | None = None,
    notes: str | None = None,
) -> SessionRecord:
    """Store a validated upload: session, raw file, episodes, series and their outcomes
    (``backend.outcome_store``), all in the caller's transaction."""
    s = SessionRecord(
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
        insert(Episode),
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
        select(Episode.id).where(Episode.session_id == s.id).order_by(Episode.index)
    ).all()
    conn.execute(
        insert(EpisodeSeries),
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
    patient: Patient,
    file_name: str | None,
    content: bytes,
    meta: UploadMeta,
    *,
    db: Session,
    recorded_at: dt.date | None = None,
    device_side: str | None = None,
    notes: str | None = None,
    sha256: str | None = None,
) -> tuple[SessionRecord, bool]:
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


def get_session(session_id: int, *, db: Session) -> SessionRecord:
    s = db.scalar(
        select(SessionRecord)
        .options(selectinload(SessionRecord.episodes))
        .where(SessionRecord.id == session_id)
    )
    if s is None:
        raise not_found("session", session_id)
    return s


#: what names an episode in every answer: id, place in its session, task, pair and gains
_EPISODE_KEY = (
    Episode.id,
    Episode.index,
    Episode.task,
    Episode.biceps_threshold,
    Episode.triceps_threshold,
    Episode.biceps_gain,
    Episode.triceps_gain,
)

#: the episode columns of a session's answer (``SessionOut.episodes``)
_EPISODE_OUT = (
    *_EPISODE_KEY,
    Episode.samples,
    Episode.duration_s,
    Episode.sample_rate_hz,
    Episode.first_row,
)
_OUTCOME_JSON = ("metrics", "flexion", "extension")


def session_answer(s: SessionRecord, *, db: Session) -> SessionOut:
    """The session's answer (``SessionOut``), its episodes and their outcomes read in one
    Core query: what ``SessionOut.model_validate(s)`` gives, without loading an ORM object
    per episode and per outcome (a 1,000-episode upload's answer took 0.2-1 s that way)."""
    stmt = (
        select(
            *_EPISODE_OUT,
            cast(Episode.flags, Text),
            EpisodeOutcome.outcomes_version,
            *(cast(getattr(EpisodeOutcome, c), Text) for c in _OUTCOME_JSON),
        )
        .outerjoin(EpisodeOutcome, EpisodeOutcome.episode_id == Episode.id)
        .where(Episode.session_id == s.id)
        .order_by(Episode.index)
    )
    names = [c.key for c in _EPISODE_OUT]
    episodes = []
    for row in db.execute(stmt):
        ep: dict[str, Any] = dict(zip(names, row[: len(names)], strict=True))
        rest: tuple[Any, ...] = tuple(row[len(names) :])  # flags, version, the JSON texts
        flags, version, *blobs = rest
        ep["flags"] = orjson.loads(flags) if flags is not None else []
        ep["outcome"] = (
            None
            if version is None
            else {
                "outcomes_version": version,
                **{c: orjson.loads(b) for c, b in zip(_OUTCOME_JSON, blobs, strict=True)},
            }
        )
        episodes.append(ep)
    fields = {f: getattr(s, f) for f in SessionOut.model_fields if f != "episodes"}
    return SessionOut.model_validate({**fields, "episodes": episodes})


def get_all_sessions(
    patient: Patient, *, db: Session, limit: int = 50, offset: int = 0
) -> tuple[list[SessionRecord], int]:
    stmt = (
        select(SessionRecord)
        .where(SessionRecord.patient_id == patient.id)
        .options(selectinload(SessionRecord.episodes))
    )
    return page(
        stmt,
        SessionRecord.recorded_at.desc().nulls_last(),
        SessionRecord.id.desc(),
        db=db,
        limit=limit,
        offset=offset,
    )


def delete_session(s: SessionRecord, *, db: Session) -> None:
    # One statement: the database cascades to episodes, series and the raw file
    # (the ORM cascade would first load every series blob).
    db.execute(delete(SessionRecord).where(SessionRecord.id == s.id))
    db.expunge(s)


def raw_file(s: SessionRecord, *, db: Session) -> bytes:
    return get_or_404(SessionFile, s.id, "raw file of session", db=db).data


# --- episodes ----------------------------------------------------------------------------------


def get_episode(episode_id: int, *, db: Session) -> Episode:
    """The episode, or a 404."""
    return get_or_404(Episode, episode_id, "episode", db=db)


def episode_arrays(episode: Episode, *, db: Session) -> dict:
    return get_or_404(EpisodeSeries, episode.id, "samples of episode", db=db).arrays()


def patient_tasks(patient: Patient, *, db: Session) -> list[str]:
    return list(
        db.scalars(
            select(Episode.task)
            .where(Episode.patient_id == patient.id)
            .distinct()
            .order_by(Episode.task)
        )
    )


#: What identifies a stored episode's data: its id, pair and gains (:func:`episode_keys`).
EpisodeKey = tuple[int, float, float, float | None, float | None]


def episode_key(e: DataEpisode) -> EpisodeKey:
    """The :data:`EpisodeKey` of an episode :func:`load_episodes` loaded."""
    return (int(e.id or 0), e.biceps_threshold, e.triceps_threshold, e.biceps_gain, e.triceps_gain)


_S = TypeVar("_S", bound=Select)


def _where_episodes(
    stmt: _S,
    patient: Patient,
    *,
    task: str | None,
    pairs: set[tuple[float, float]] | None,
    session_ids: Sequence[int] | None,
    since: dt.date | None,
) -> _S:
    stmt = stmt.where(Episode.patient_id == patient.id)
    if task is not None:
        stmt = stmt.where(Episode.task == task)
    if pairs is not None:
        stmt = stmt.where(
            tuple_(Episode.biceps_threshold, Episode.triceps_threshold).in_(sorted(pairs))
        )
    if session_ids is not None:
        stmt = stmt.where(Episode.session_id.in_(session_ids))
    if since is not None:
        stmt = stmt.join(SessionRecord, SessionRecord.id == Episode.session_id).where(
            (SessionRecord.recorded_at >= since)
            | (SessionRecord.recorded_at.is_(None) & (SessionRecord.created_at >= since))
        )
    return stmt.order_by(Episode.session_id, Episode.index)


def episode_keys(
    patient: Patient,
    *,
    db: Session,
    task: str | None = None,
    pairs: set[tuple[float, float]] | None = None,
    session_ids: Sequence[int] | None = None,
    since: dt.date | None = None,
) -> list[EpisodeKey]:
    """(id, biceps and triceps thresholds, gains) of the episodes :func:`load_episodes` loads.

    Cheap (no arrays): a key for answers computed from those episodes. Stored samples are
    never changed and ids are never reused, so the same keys mean the same data.
    """
    cols = (
        Episode.id,
        Episode.biceps_threshold,
        Episode.triceps_threshold,
        Episode.biceps_gain,
        Episode.triceps_gain,
    )
    stmt = _where_episodes(
        select(*cols), patient, task=task, pairs=pairs, session_ids=session_ids, since=since
    )
    return [tuple(row) for row in db.execute(stmt)]  # type: ignore[misc]


def load_episodes(
    patient: Patient,
    *,
    db: Session,
    task: str | None = None,
    pairs: set[tuple[float, float]] | None = None,
    session_ids: Sequence[int] | None = None,
    since: dt.date | None = None,
) -> list[DataEpisode]:
    """A patient's episodes with their arrays, in one query (optionally one task / some pairs)."""
    cols = (
        *_EPISODE_KEY,
        Episode.first_row,
        Episode.flags,
        *(getattr(EpisodeSeries, f) for f in SERIES_FIELDS),
        EpisodeSeries.channels,
    )
    # Core rows, not ORM objects: this is the hot path of traces and training.
    stmt = _where_episodes(
        select(*cols).join(EpisodeSeries, EpisodeSeries.episode_id == Episode.id),
        patient,
        task=task,
        pairs=pairs,
        session_ids=session_ids,
        since=since,
    )
    out = []
    for row in db.execute(stmt):
        ep_id, index, ep_task, th_b, th_t, g_b, g_t, first_row, flags, *blobs, chans = row
        t, angle, e_b, e_t = (decode_array(b) for b in blobs)  # SERIES_FIELDS order
        ep = DataEpisode(
            ep_task,
            th_b,
            th_t,
            t,
            angle,
            e_b,
            e_t,
            g_b,
            g_t,
            index,
            ep_id,
            first_row,
            channels=decode_channels(chans),
        )
        ep.flags.extend(flags or [])
        out.append(ep)
    return out
