"""The model registry, its recommendations and the applied settings (``db=`` keyword-only).

A model row is written by the runner when its job succeeds; it is stale when
the trainable episodes of its scope changed since (``dataset.fingerprint``).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import rows
from backend.db import AppliedSettingRow, ModelRow, PatientRow
from backend.errors import Invalid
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
    )


def record_applied(
    patient: PatientRow,
    *,
    db: Session,
    task: str,
    biceps_threshold: float,
    triceps_threshold: float,
    source: str,
    model_id: int | None = None,
    notes: str | None = None,
    applied_by: str | None = None,
) -> AppliedSettingRow:
    if model_id is not None:
        # one answer whether the model is missing or another patient's: no existence oracle
        model = db.get(ModelRow, model_id)
        if model is None or model.patient_id != patient.id:
            raise Invalid(
                f"model {model_id} is not a model of patient {patient.code}", column="model_id"
            )
    row = AppliedSettingRow(
        patient_id=patient.id,
        task=task,
        biceps_threshold=biceps_threshold,
        triceps_threshold=triceps_threshold,
        source=source,
        model_id=model_id,
        notes=notes,
        applied_by=applied_by,
    )
    db.add(row)
    db.flush()
    return row


def get_all_applied(
    patient: PatientRow, *, db: Session, task: str | None = None, limit: int = 50, offset: int = 0
) -> tuple[list[AppliedSettingRow], int]:
    return rows.newest_of_patient(
        AppliedSettingRow, patient.id, db=db, task=task, limit=limit, offset=offset
    )
