"""Patients: use cases (create, rename, delete: its training jobs are cancelled first) and reads
(by id or code, visible to the caller, per-patient counts). Codes are NFC and no look-alike of one
the caller sees (``backend.labels``, ADR 0016). Every function takes the keyword-only ``db``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from backend.db import (
    EpisodeRow,
    PatientRow,
    SessionRow,
)
from backend.errors import Conflict
from backend.labels import code_skeleton, first_difference, normal_code
from backend.rows import get_or_404, page
from backend.training.cancel import cancel_patient_jobs


def get_patient(patient_id: int, *, db: Session) -> PatientRow:
    """The patient, or a 404."""
    return get_or_404(PatientRow, patient_id, "patient", db=db)


def _visible(stmt: Select, db: Session) -> Select:
    """``stmt`` on patients narrowed to those the request's principal may see (if bound)."""
    visible = db.info.get("visible_patients")
    return stmt if visible is None else stmt.where(PatientRow.id.in_(visible))


def get_patient_by_code(code: str, *, db: Session) -> PatientRow | None:
    """The patient with ``code`` among those the caller sees; 409 if several have it.

    Codes are unique among the patients one user sees, not in the whole database
    (ADR 0004): an operator (CLI) sees them all and may meet two.
    """
    code = normal_code(code)
    rows = db.scalars(_visible(select(PatientRow).where(PatientRow.code == code), db)).all()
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
    stmt = select(PatientRow.id, PatientRow.code).where(
        PatientRow.code_skeleton == code_skeleton(code)
    )
    if renaming is not None:
        stmt = stmt.where(PatientRow.id != renaming)
    twins = db.execute(_visible(stmt, db).order_by(PatientRow.id).limit(10)).all()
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
) -> tuple[list[PatientRow], int]:
    """Patients by code; only those in ``visible_to`` (ids or a subquery) when given.

    By default the filter is the one the request's guard put on the session
    (``backend.auth.access``): a clinician or viewer lists only their patients.
    """
    stmt = select(PatientRow)
    visible = visible_to if visible_to is not None else db.info.get("visible_patients")
    if visible is not None:
        stmt = stmt.where(PatientRow.id.in_(visible))
    if q:
        stmt = stmt.where(PatientRow.code.contains(normal_code(q), autoescape=True))
    return page(stmt, PatientRow.code, db=db, limit=limit, offset=offset)


def create_patient(code: str, notes: str | None = None, *, db: Session) -> PatientRow:
    """A new patient; 409 when a patient the caller can see has the code or a look-alike.

    The code is kept in NFC (``backend.labels.normal_code``), whoever calls.
    """
    code = normal_code(code)
    _refuse_taken_code(code, db=db)
    p = PatientRow(code=code, notes=notes)
    db.add(p)
    db.flush()
    return p


def update_patient(
    p: PatientRow,
    *,
    db: Session,
    code: str | None = None,
    notes: str | None = None,
    device_side: str | None = None,
    device_serial: str | None = None,
    fields: set[str],
) -> PatientRow:
    """Change the ``fields`` given (a field given as None is cleared, except the code)."""
    if "code" in fields and code is not None and normal_code(code) != p.code:
        code = normal_code(code)
        _refuse_taken_code(code, db=db, renaming=p.id)
        p.code = code
    if "notes" in fields:
        p.notes = notes
    if "device_side" in fields:
        p.device_side = device_side
    if "device_serial" in fields:
        p.device_serial = device_serial
    db.flush()
    return p


def delete_patient(p: PatientRow, *, db: Session) -> None:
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
            select(SessionRow.patient_id, func.count())
            .where(SessionRow.patient_id.in_(patient_ids))
            .group_by(SessionRow.patient_id)
        ).all()
    )
    eps: dict[int, int] = {}
    tasks: dict[int, list[str]] = {}
    for pid, task, n in db.execute(
        select(EpisodeRow.patient_id, EpisodeRow.task, func.count())
        .where(EpisodeRow.patient_id.in_(patient_ids))
        .group_by(EpisodeRow.patient_id, EpisodeRow.task)
    ).all():
        eps[pid] = eps.get(pid, 0) + n
        tasks.setdefault(pid, []).append(task)
    return {
        pid: PatientStats(sess.get(pid, 0), eps.get(pid, 0), sorted(tasks.get(pid, [])))
        for pid in patient_ids
    }
