"""Training data: which stored episodes go into a model, their fingerprint, the scope plan.

The rule for a trainable episode is :func:`is_trainable` (an episode with any
flag, e.g. ``short``, is kept and shown but left out of training); what a set
of episodes must hold to train a model is :func:`models.data.threshold_ranges`;
which models a scope trains is :func:`models.data.plan_models`. This module
applies them to a patient's stored episodes and turns their errors into 422s.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import sessions
from backend.db import EpisodeRow, PatientRow
from backend.errors import Invalid
from models.data import (
    EmptyDatasetError,
    InsufficientThresholdsError,
    ModelPlan,
    ScopeError,
    plan_models,
    threshold_ranges,
)
from models.episode import Episode as DataEpisode

#: The error code of each refusal from models.data.
_CODES = {
    EmptyDatasetError: "no_data",
    ScopeError: "invalid_scope",
    InsufficientThresholdsError: "insufficient_thresholds",
}


def _refused(exc: ValueError, message: str) -> Invalid:
    """422 naming the scope, with the code of ``exc``'s kind of refusal."""
    return Invalid(message, column="scope", code=_CODES[type(exc)])


def is_trainable(flags: Sequence[str] | None) -> bool:
    """An episode trains a model unless ingestion flagged it."""
    return not flags


def plan(patient: PatientRow, scope: str, *, db: Session) -> list[ModelPlan]:
    """The models to train for a requested scope (``all``, ``combined`` or a task); 422 if none."""
    try:
        return plan_models(sessions.patient_tasks(patient, db=db), scope)
    except EmptyDatasetError as exc:
        raise Invalid(
            f"patient {patient.code} has no sessions yet: upload sessions first",
            column="scope",
            code="no_data",
        ) from exc
    except ScopeError as exc:
        raise Invalid(
            f"patient {patient.code}: {exc}", column="scope", code="invalid_scope"
        ) from exc


def training_set(
    patient: PatientRow,
    task: str | None,
    *,
    db: Session,
    session_ids: Sequence[int] | None = None,
    since: dt.date | None = None,
) -> list[DataEpisode]:
    """The trainable episodes a model of ``task`` (None: all tasks) learns from.

    422 naming what to record when they cannot train a model.
    """
    episodes = [
        e
        for e in sessions.load_episodes(
            patient, db=db, task=task, session_ids=session_ids, since=since
        )
        if is_trainable(e.flags)
    ]
    name = task if task is not None else "combined"
    try:
        threshold_ranges(episodes)
    except EmptyDatasetError as exc:
        raise _refused(
            exc,
            f"no episodes to train the {name} model on (episodes shorter than "
            "the minimum duration are left out): upload sessions first",
        ) from exc
    except InsufficientThresholdsError as exc:
        raise _refused(exc, f"the {name} model: {exc}") from exc
    return episodes


def fingerprint(patient_id: int, task: str | None, *, db: Session) -> str:
    """A hash of every trainable episode of the scope now: a model whose hash differs is stale."""
    stmt = select(EpisodeRow.id, EpisodeRow.flags).where(EpisodeRow.patient_id == patient_id)
    if task is not None:
        stmt = stmt.where(EpisodeRow.task == task)
    ids = sorted(i for i, flags in db.execute(stmt) if is_trainable(flags))
    return hashlib.sha256(json.dumps(ids).encode()).hexdigest()
