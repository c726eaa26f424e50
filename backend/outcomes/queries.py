"""Outcomes read back: per episode (``episode_outcomes_of``, ratings included) and per pair
(``pair_outcomes_of``, the outcomes answer and its CSV rows), the stored metrics by episode,
the episodes whose outcomes are stale, and a patient's ratings. Every function takes the
database session as the keyword-only ``db``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import orjson
from sqlalchemy import Text, or_, select, type_coerce
from sqlalchemy.orm import Session

from backend import rows
from backend.db import EpisodeRow, OutcomeRow, PatientRow, RatingRow
from backend.errors import NotFound
from backend.report.tables import to_csv
from backend.training.dataset import is_trainable
from models import outcomes as om


@dataclass(frozen=True)
class StoredOutcome:
    """One stored episode's outcomes, with the ratings that apply to it (its own and its pair's)."""

    episode_id: int
    session_id: int
    task: str
    biceps_threshold: float
    triceps_threshold: float
    biceps_gain: float | None
    triceps_gain: float | None
    metrics: dict[str, float | None]
    flexion: dict[str, float | None]
    extension: dict[str, float | None]
    ratings: tuple[float, ...] = ()

    @property
    def pair(self) -> tuple[float, float]:
        return (float(self.biceps_threshold), float(self.triceps_threshold))


def stale_episode_ids(*, db: Session) -> list[int]:
    """Episodes with no outcomes, or outcomes of an older ``OUTCOMES_VERSION``."""
    stmt = (
        select(EpisodeRow.id)
        .outerjoin(OutcomeRow, OutcomeRow.episode_id == EpisodeRow.id)
        .where(
            or_(
                OutcomeRow.episode_id.is_(None),
                OutcomeRow.outcomes_version < om.OUTCOMES_VERSION,
            )
        )
        .order_by(EpisodeRow.id)
    )
    return list(db.scalars(stmt))


def _pair_key(task: str, th_b: float, th_t: float) -> tuple[str, float, float]:
    return (task, float(th_b), float(th_t))


def _ratings(patient: PatientRow, task: str, *, db: Session) -> tuple[dict, dict]:
    """``({episode_id: [ratings]}, {(task, th_b, th_t): [pair ratings]})`` of a task."""
    by_episode: dict[int, list[float]] = {}
    by_pair: dict[tuple[str, float, float], list[float]] = {}
    rows = db.execute(
        select(
            RatingRow.episode_id,
            RatingRow.task,
            RatingRow.biceps_threshold,
            RatingRow.triceps_threshold,
            RatingRow.rating,
        ).where(RatingRow.patient_id == patient.id, RatingRow.task == task)
    )
    for ep_id, r_task, th_b, th_t, value in rows:
        if ep_id is None:
            by_pair.setdefault(_pair_key(r_task, th_b, th_t), []).append(float(value))
        else:
            by_episode.setdefault(ep_id, []).append(float(value))
    return by_episode, by_pair


def _raw_json(column: Any) -> Any:
    """``column`` as its stored text where the database keeps JSON as text (SQLite): decoded
    with orjson (``_loads``), several times faster than the JSON type's ``json.loads``."""
    return type_coerce(column, Text).label(column.key)


def _loads(value: Any) -> Any:
    """A JSON value from ``_raw_json``: text is parsed; PostgreSQL's driver hands back objects."""
    if isinstance(value, str | bytes):
        return orjson.loads(value)
    return value


def episode_outcomes_of(
    patient: PatientRow, task: str, *, db: Session, trainable_only: bool = True
) -> list[StoredOutcome]:
    """The stored outcomes of a patient's episodes of ``task``, in upload order.

    ``trainable_only``: only the episodes a model trains on (``jobs.dataset.is_trainable``).
    ``ratings``: the episode's own ratings, then its pair's (task and thresholds).
    """
    stmt = (
        select(
            EpisodeRow.id,
            EpisodeRow.session_id,
            EpisodeRow.task,
            EpisodeRow.biceps_threshold,
            EpisodeRow.triceps_threshold,
            EpisodeRow.biceps_gain,
            EpisodeRow.triceps_gain,
            EpisodeRow.flags,
            *(_raw_json(c) for c in (OutcomeRow.metrics, OutcomeRow.flexion, OutcomeRow.extension)),
        )
        .join(OutcomeRow, OutcomeRow.episode_id == EpisodeRow.id)
        .where(EpisodeRow.patient_id == patient.id, EpisodeRow.task == task)
        .order_by(EpisodeRow.session_id, EpisodeRow.index)
    )
    by_episode, by_pair = _ratings(patient, task, db=db)
    out = []
    for ep_id, sid, ep_task, th_b, th_t, g_b, g_t, flags, *raw in db.execute(stmt):
        if trainable_only and not is_trainable(flags):
            continue
        metrics, flex, ext = (_loads(v) for v in raw)
        rated = (*by_episode.get(ep_id, ()), *by_pair.get(_pair_key(ep_task, th_b, th_t), ()))
        out.append(
            StoredOutcome(ep_id, sid, ep_task, th_b, th_t, g_b, g_t, metrics, flex, ext, rated)
        )
    return out


def rating_summary(values: Iterable[float]) -> dict[str, float | int | None]:
    """``{"mean", "count"}`` of ratings (``mean`` None without any)."""
    vals = list(values)
    return {"mean": math.fsum(vals) / len(vals) if vals else None, "count": len(vals)}


def pair_outcomes_of(patient: PatientRow, task: str, *, db: Session) -> list[dict[str, Any]]:
    """Per threshold pair and gains (never pooled): episodes, metrics with 95% t-intervals,
    and the pair's ratings (its episodes' and its own).

    Every stored episode of the task counts, flagged ones included (the evidence view
    shows what was recorded); ``episode_outcomes_of`` is the trainable view.
    """
    by_episode, by_pair = _ratings(patient, task, db=db)
    groups: dict[tuple, list[StoredOutcome]] = {}
    for o in episode_outcomes_of(patient, task, db=db, trainable_only=False):
        key = (o.biceps_threshold, o.triceps_threshold, o.biceps_gain, o.triceps_gain)
        groups.setdefault(key, []).append(o)
    out = []
    for (th_b, th_t, g_b, g_t), group in sorted(
        groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0, kv[0][3] or 0)
    ):
        ratings = [r for o in group for r in by_episode.get(o.episode_id, ())]
        ratings += by_pair.get(_pair_key(task, th_b, th_t), [])
        out.append(
            {
                "biceps_threshold": th_b,
                "triceps_threshold": th_t,
                "biceps_gain": g_b,
                "triceps_gain": g_t,
                "episodes": len(group),
                "metrics": om.pair_outcomes(
                    [
                        {"metrics": o.metrics, "flexion": o.flexion, "extension": o.extension}
                        for o in group
                    ]
                ),
                "rating": rating_summary(ratings),
            }
        )
    return out


def outcomes_answer(
    patient: PatientRow,
    task: str,
    *,
    db: Session,
    scores: Mapping[tuple[float, float], dict[str, float]] | None = None,
    objective: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The outcomes answer: ``{"task", "metrics": [registry], "objective", "pairs": [...]}``.

    ``scores``: per (biceps, triceps), the pair's score in the task's one assessment
    (``backend.recommendations.answer.pair_scores``), set as each pair's ``score`` (None
    for a pair without trainable episodes); ``objective`` says which objective scored them.
    """
    pairs = pair_outcomes_of(patient, task, db=db)
    set_scores(pairs, scores or {})
    return {"task": task, "metrics": om.metric_registry(), "objective": objective, "pairs": pairs}


def set_scores(
    pairs: Iterable[dict[str, Any]], scores: Mapping[tuple[float, float], dict[str, float]]
) -> None:
    """Set each pair's ``score`` from ``scores`` (keyed by the thresholds: the assessment
    scores a pair, whatever its gains), None for a pair without one: for the outcomes
    answer and the report's evidence rows alike."""
    for p in pairs:
        p["score"] = scores.get((float(p["biceps_threshold"]), float(p["triceps_threshold"])))


def metrics_by_episode(episode_ids: Sequence[Any], *, db: Session) -> dict[int, dict]:
    """``{episode_id: metrics}`` of stored episodes (the summary's source for range and SPARC)."""
    ids = [int(i) for i in episode_ids if i is not None]
    if not ids:
        return {}
    rows = db.execute(
        select(OutcomeRow.episode_id, OutcomeRow.metrics).where(OutcomeRow.episode_id.in_(ids))
    )
    return {ep_id: metrics for ep_id, metrics in rows}


# --- the spreadsheet form ----------------------------------------------------------------


def outcomes_csv(answer: dict[str, Any]) -> str:
    """One row per pair and gains: ``rating.mean``, ``rating.count``, then per metric
    ``<name>.mean``, ``.ci_low``, ``.ci_high`` and ``<name>.flexion.mean`` ... (the JSON
    answer flattened by ``backend.report.tables.to_csv``, spreadsheet-safe cells)."""
    rows = [
        {
            "biceps_threshold": p["biceps_threshold"],
            "triceps_threshold": p["triceps_threshold"],
            "biceps_gain": p["biceps_gain"],
            "triceps_gain": p["triceps_gain"],
            "episodes": p["episodes"],
            "rating": p["rating"],
            "score": p.get("score"),
            **p["metrics"],
        }
        for p in answer["pairs"]
    ]
    return to_csv(rows, {"task": answer["task"]})


def require_recorded(
    patient: PatientRow,
    task: str,
    pair: tuple[float, float],
    *,
    db: Session,
    column: str = "biceps_threshold",
) -> None:
    """A :class:`NotFound` naming ``column`` unless the patient has an episode of ``task``
    at ``pair`` (biceps, triceps): a pair is rated or compared only where it was recorded."""
    b, t = float(pair[0]), float(pair[1])
    recorded = db.scalar(
        select(EpisodeRow.id)
        .where(
            EpisodeRow.patient_id == patient.id,
            EpisodeRow.task == task,
            EpisodeRow.biceps_threshold == b,
            EpisodeRow.triceps_threshold == t,
        )
        .limit(1)
    )
    if recorded is None:
        raise NotFound(
            f"patient {patient.code} has no episodes of task {task!r} at thresholds {b:g}/{t:g}",
            column=column,
        )


def list_ratings(
    patient: PatientRow, *, db: Session, task: str | None = None, limit: int = 50, offset: int = 0
) -> tuple[list[RatingRow], int]:
    """A patient's ratings, newest first (optionally of one task)."""
    return rows.patient_page(RatingRow, patient.id, db=db, task=task, limit=limit, offset=offset)
