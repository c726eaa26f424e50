"""Sessions and episodes read back: a session and its answer, a patient's sessions, the raw file,
the export (``export_csv``), an episode and its arrays, a patient's tasks, and the stored episodes
as ``models.episode.Episode`` (``load_episodes``) with the keys that name their data
(``episode_keys``).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from typing import Any, TypeVar

import orjson
from sqlalchemy import Select, Text, cast, select, tuple_
from sqlalchemy.orm import Session, selectinload

from backend.db import (
    SERIES_FIELDS,
    EpisodeRow,
    EpisodeSeriesRow,
    OutcomeRow,
    PatientRow,
    SessionFileRow,
    SessionRow,
    decode_array,
    decode_channels,
)
from backend.errors import Invalid, NotFound, not_found
from backend.ingest.writers import to_canonical_csv
from backend.rows import get_or_404, page
from backend.schemas import SessionOut
from models.episode import Episode as DataEpisode


def get_session(session_id: int, *, db: Session) -> SessionRow:
    s = db.scalar(
        select(SessionRow)
        .options(selectinload(SessionRow.episodes))
        .where(SessionRow.id == session_id)
    )
    if s is None:
        raise not_found("session", session_id)
    return s


#: what names an episode in every answer: id, place in its session, task, pair and gains
_EPISODE_KEY = (
    EpisodeRow.id,
    EpisodeRow.index,
    EpisodeRow.task,
    EpisodeRow.biceps_threshold,
    EpisodeRow.triceps_threshold,
    EpisodeRow.biceps_gain,
    EpisodeRow.triceps_gain,
)


#: the episode columns of a session's answer (``SessionOut.episodes``)
_EPISODE_OUT = (
    *_EPISODE_KEY,
    EpisodeRow.samples,
    EpisodeRow.duration_s,
    EpisodeRow.sample_rate_hz,
    EpisodeRow.first_row,
)


_OUTCOME_JSON = ("metrics", "flexion", "extension")


def session_answer(s: SessionRow, *, db: Session) -> SessionOut:
    """The session's answer (``SessionOut``), its episodes and their outcomes read in one
    Core query: what ``SessionOut.model_validate(s)`` gives, without loading an ORM object
    per episode and per outcome (a 1,000-episode upload's answer took 0.2-1 s that way)."""
    stmt = (
        select(
            *_EPISODE_OUT,
            cast(EpisodeRow.flags, Text),
            OutcomeRow.outcomes_version,
            *(cast(getattr(OutcomeRow, c), Text) for c in _OUTCOME_JSON),
        )
        .outerjoin(OutcomeRow, OutcomeRow.episode_id == EpisodeRow.id)
        .where(EpisodeRow.session_id == s.id)
        .order_by(EpisodeRow.index)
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
    patient: PatientRow, *, db: Session, limit: int = 50, offset: int = 0
) -> tuple[list[SessionRow], int]:
    stmt = (
        select(SessionRow)
        .where(SessionRow.patient_id == patient.id)
        .options(selectinload(SessionRow.episodes))
    )
    return page(
        stmt,
        SessionRow.recorded_at.desc().nulls_last(),
        SessionRow.id.desc(),
        db=db,
        limit=limit,
        offset=offset,
    )


def raw_file(s: SessionRow, *, db: Session) -> bytes:
    return get_or_404(SessionFileRow, s.id, "raw file of session", db=db).data


def export_csv(s: SessionRow, *, db: Session) -> bytes:
    """The session's episodes as exotune's canonical CSV (``backend.ingest.writers``): no
    identifiers, no raw extras; it uploads again as the same episodes."""
    return to_canonical_csv(load_episodes(s.patient, db=db, session_ids=[s.id]))


def get_episode(episode_id: int, *, db: Session) -> EpisodeRow:
    """The episode, or a 404."""
    return get_or_404(EpisodeRow, episode_id, "episode", db=db)


def episode_arrays(episode: EpisodeRow, *, db: Session) -> dict:
    return get_or_404(EpisodeSeriesRow, episode.id, "samples of episode", db=db).arrays()


def patient_tasks(patient: PatientRow, *, db: Session) -> list[str]:
    return list(
        db.scalars(
            select(EpisodeRow.task)
            .where(EpisodeRow.patient_id == patient.id)
            .distinct()
            .order_by(EpisodeRow.task)
        )
    )


def resolve_task(patient: PatientRow, task: str | None, *, db: Session) -> str:
    """The task a request is about: ``task``, which the patient must have recorded
    (:class:`NotFound`, naming the patient's tasks), or when None the patient's only task
    (:class:`Invalid` ``missing_task`` when the patient has several, or none)."""
    tasks = patient_tasks(patient, db=db)
    if task is None:
        if len(tasks) == 1:
            return tasks[0]
        raise Invalid(
            "task is required: this patient has "
            + (f"the tasks {', '.join(tasks)}" if tasks else "no sessions yet"),
            column="task",
            code="missing_task",
        )
    _check_recorded(patient, task, tasks)
    return task


def resolve_tasks(patient: PatientRow, task: str | None, *, db: Session) -> list[str]:
    """The tasks a report is about: ``task`` (:class:`NotFound` unless the patient has it),
    or all of the patient's."""
    tasks = patient_tasks(patient, db=db)
    if task is None:
        return tasks
    _check_recorded(patient, task, tasks, none="; the patient has no sessions yet")
    return [task]


def _check_recorded(
    patient: PatientRow, task: str, tasks: Sequence[str], *, none: str = ""
) -> None:
    """:class:`NotFound` unless ``task`` is one of the patient's ``tasks``, naming them
    (``none``: said instead when there are none)."""
    if task not in tasks:
        raise NotFound(
            f"patient {patient.code} has no episodes of task {task!r}"
            + (f"; tasks: {', '.join(tasks)}" if tasks else none),
            column="task",
        )


def upload_times(
    patient: PatientRow, session_ids: Sequence[int], *, db: Session
) -> dict[int, dt.datetime]:
    """When each of ``patient``'s sessions ``session_ids`` was uploaded (``created_at``, in
    UTC), by id."""
    if not session_ids:
        return {}
    rows = db.execute(
        select(SessionRow.id, SessionRow.created_at).where(
            SessionRow.patient_id == patient.id, SessionRow.id.in_(list(set(session_ids)))
        )
    )
    return {int(i): (t if t.tzinfo is not None else t.replace(tzinfo=dt.UTC)) for i, t in rows}


#: What identifies a stored episode's data: its id, pair and gains (:func:`episode_keys`).
EpisodeKey = tuple[int, float, float, float | None, float | None]


def episode_key(e: DataEpisode) -> EpisodeKey:
    """The :data:`EpisodeKey` of an episode :func:`load_episodes` loaded."""
    return (int(e.id or 0), e.biceps_threshold, e.triceps_threshold, e.biceps_gain, e.triceps_gain)


_S = TypeVar("_S", bound=Select)


def _where_episodes(
    stmt: _S,
    patient: PatientRow,
    *,
    task: str | None,
    pairs: set[tuple[float, float]] | None,
    session_ids: Sequence[int] | None,
    since: dt.date | None,
) -> _S:
    stmt = stmt.where(EpisodeRow.patient_id == patient.id)
    if task is not None:
        stmt = stmt.where(EpisodeRow.task == task)
    if pairs is not None:
        stmt = stmt.where(
            tuple_(EpisodeRow.biceps_threshold, EpisodeRow.triceps_threshold).in_(sorted(pairs))
        )
    if session_ids is not None:
        stmt = stmt.where(EpisodeRow.session_id.in_(session_ids))
    if since is not None:
        stmt = stmt.join(SessionRow, SessionRow.id == EpisodeRow.session_id).where(
            (SessionRow.recorded_at >= since)
            | (SessionRow.recorded_at.is_(None) & (SessionRow.created_at >= since))
        )
    return stmt.order_by(EpisodeRow.session_id, EpisodeRow.index)


def episode_keys(
    patient: PatientRow,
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
        EpisodeRow.id,
        EpisodeRow.biceps_threshold,
        EpisodeRow.triceps_threshold,
        EpisodeRow.biceps_gain,
        EpisodeRow.triceps_gain,
    )
    stmt = _where_episodes(
        select(*cols), patient, task=task, pairs=pairs, session_ids=session_ids, since=since
    )
    return [tuple(row) for row in db.execute(stmt)]  # type: ignore[misc]


def load_episodes(
    patient: PatientRow,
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
        EpisodeRow.first_row,
        EpisodeRow.flags,
        *(getattr(EpisodeSeriesRow, f) for f in SERIES_FIELDS),
        EpisodeSeriesRow.channels,
    )
    # Core rows, not ORM objects: this is the hot path of traces and training.
    stmt = _where_episodes(
        select(*cols).join(EpisodeSeriesRow, EpisodeSeriesRow.episode_id == EpisodeRow.id),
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
