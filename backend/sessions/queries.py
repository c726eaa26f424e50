"""Sessions and episodes read back: a session and its answer, a patient's sessions, the raw file,
an episode and its arrays, a patient's tasks, and the stored episodes as ``models.episode.Episode``
(``load_episodes``) with the keys that name their data (``episode_keys``).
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
    Episode,
    EpisodeOutcome,
    EpisodeSeries,
    Patient,
    SessionFile,
    SessionRecord,
    decode_array,
    decode_channels,
)
from backend.errors import not_found
from backend.rows import get_or_404, page
from backend.schemas import SessionOut
from models.episode import Episode as DataEpisode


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


def raw_file(s: SessionRecord, *, db: Session) -> bytes:
    return get_or_404(SessionFile, s.id, "raw file of session", db=db).data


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
