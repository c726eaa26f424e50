"""Stopping a patient's jobs when the patient is deleted (``patients.delete_patient``).

Apart from ``jobs.service`` because it needs nothing but the job table: the patient use
cases call it, and ``jobs.service`` (which reads episodes through ``sessions``) would
make an import cycle of them.
"""

from __future__ import annotations

from sqlalchemy import update
from sqlalchemy.orm import Session

from backend.db import JobRow, PatientRow, utcnow

PATIENT_DELETED = "patient deleted"


def cancel_patient_jobs(patient: PatientRow, *, db: Session) -> None:
    """Before the patient is deleted (same transaction): its queued jobs end cancelled, its
    running ones get the cancel flag. The rows then go with the patient (ON DELETE CASCADE);
    a worker running one finds its row gone at its next check and stops without a model
    (``runner``: cancelled, "patient deleted")."""
    db.execute(
        update(JobRow)
        .where(JobRow.patient_id == patient.id, JobRow.status.in_(("queued", "running")))
        .values(cancel_requested=True, error=PATIENT_DELETED)
        .execution_options(synchronize_session=False)
    )
    db.execute(
        update(JobRow)
        .where(JobRow.patient_id == patient.id, JobRow.status == "queued")
        .values(status="cancelled", finished_at=utcnow())
        .execution_options(synchronize_session=False)
    )
