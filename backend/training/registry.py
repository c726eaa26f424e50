"""The model registry and its recommendations (``db=`` keyword-only).

A model row is written by the runner when its job succeeds; it is stale when
the trainable episodes of its scope changed since (``dataset.fingerprint``).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import rows
from backend.db import ModelRow, PatientRow
from backend.training import dataset
from models.recommendation import Recommendation  # torch-free: the web process reads these


def get_model(model_id: int, *, db: Session) -> ModelRow:
    """The model, or a 404."""
    return rows.get_or_404(ModelRow, model_id, "model", db=db)


def get_all_models(
    patient: PatientRow, *, db: Session, limit: int = 50, offset: int = 0
) -> tuple[list[ModelRow], int]:
    return rows.page(
        select(ModelRow).where(ModelRow.patient_id == patient.id),
        ModelRow.id.desc(),
        db=db,
        limit=limit,
        offset=offset,
    )


def model_ids_of_jobs(job_ids: Sequence[int], *, db: Session) -> dict[int, int]:
    if not job_ids:
        return {}
    rows = db.execute(
        select(ModelRow.job_id, ModelRow.id).where(ModelRow.job_id.in_(job_ids))
    ).all()
    return {int(j): int(m) for j, m in rows if j is not None}


def is_stale(model: ModelRow, *, db: Session) -> bool:
    return model.dataset.get("patient_data_sha256") != dataset.fingerprint(
        model.patient_id, model.task, db=db
    )


RECOMMENDATION_FIELDS = tuple(f.name for f in dataclasses.fields(Recommendation))


@dataclass(frozen=True, kw_only=True)
class ModelRecommendation(Recommendation):
    """A task's recommendation with the registry's facts about the model it comes from
    (``model_id``, ``model_scope``, ``stale``: None when no model covers the task yet;
    ``created_at``: when the model was made, or when the estimate's data last changed)."""

    model_id: int | None = None
    model_scope: str | None = None
    created_at: dt.datetime
    stale: bool | None = None
    dynamic: dict[str, Any] | None = None


def dynamic_of(model: ModelRow | None, task: str) -> dict[str, Any] | None:
    """The guard's verdict stored with ``model`` for ``task`` (``models.guard.decide``, kept by
    the training run with the model's id), in the answer's shape; None when the model has
    none (no model, or one trained before the guard)."""
    stored = (model.recommendation or {}).get(task) if model is not None else None
    d = stored.get("dynamic") if isinstance(stored, dict) else None
    if not isinstance(d, dict) or not isinstance(d.get("offered"), bool):
        return None
    episode = d.get("episode_most_different")
    return {
        "offered": d["offered"],
        "gain": d.get("gain"),
        "objective_gain": d.get("objective_gain"),
        "reason": d.get("reason", ""),
        "model_id": d.get("model_id", model.id),  # type: ignore[union-attr]
        "held_pair": d.get("held_pair"),
        "schedule": d.get("schedule"),
        "episode_most_different": episode
        if d.get("episode_most_different_is") == "id" and isinstance(episode, int)
        else None,
    }


def recommendation_item(model: ModelRow, task: str, *, stale: bool) -> ModelRecommendation | None:
    """One task's recommendation from a model row (None when the model has none for it)."""
    rec = model.recommendation.get(task)
    if rec is None:
        return None
    typed = Recommendation.from_stored(task, rec, model.evaluation)
    return ModelRecommendation(
        **{name: getattr(typed, name) for name in RECOMMENDATION_FIELDS},
        model_id=model.id,
        model_scope=model.scope,
        created_at=model.created_at,
        stale=stale,
        dynamic=dynamic_of(model, task),
    )
