"""Applied settings: which pair a clinician set on the device, and where it came from.

``record_applied`` stores one (table ``applied_setting``); ``get_all_applied`` pages a
patient's, newest first; ``last_applied`` is the pair a recommendation calls ``current``.
Every function takes the database session as the keyword-only ``db``.
"""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import rows
from backend.db import AppliedSettingRow, ModelRow, PatientRow
from backend.errors import Invalid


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
    """Store a pair set on the device; a 422 naming ``model_id`` unless it is the patient's."""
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
    """A patient's applied settings, newest first (optionally of one task)."""
    return rows.patient_page(
        AppliedSettingRow, patient.id, db=db, task=task, limit=limit, offset=offset
    )


def last_applied(patient: PatientRow, task: str, *, db: Session) -> AppliedSettingRow | None:
    """The pair last set on the device for ``task``, or None."""
    return db.scalar(
        select(AppliedSettingRow)
        .where(AppliedSettingRow.patient_id == patient.id, AppliedSettingRow.task == task)
        .order_by(AppliedSettingRow.created_at.desc(), AppliedSettingRow.id.desc())
        .limit(1)
    )
