"""Which patients a principal may see, and the creator's access to a patient it creates.

Admins and API keys see every patient (a key serves the clinic; its scopes limit
what it may do, not whom). Clinicians and viewers see the patients an admin granted
them and the ones they created: creating a patient grants its creator access, in
the same transaction, through an ORM hook on the request's database session.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Select, event, insert, select
from sqlalchemy.orm import Session

from backend.auth.audit import AuditContext
from backend.auth.principal import Principal
from backend.db import PatientAccessRow, PatientRow

PRINCIPAL_KEY = "principal"  # Session.info key: the request's principal
VISIBLE_KEY = "visible_patients"  # Session.info key: read by patients.get_all_patients
AUDIT_KEY = "audit"  # Session.info key: the request's AuditContext


def visible_patients(principal: Principal | None) -> Select | list[int] | None:
    """Patient ids ``principal`` may see, as a subquery; None: all of them."""
    if principal is None:
        return []  # fail closed: no principal, no patient
    if principal.sees_all_patients:
        return None
    return select(PatientAccessRow.patient_id).where(PatientAccessRow.user_id == principal.id)


def may_see(principal: Principal | None, patient_id: int, *, db: Session) -> bool:
    if principal is None:
        return False
    if principal.sees_all_patients:
        return True
    return db.get(PatientAccessRow, {"user_id": principal.id, "patient_id": patient_id}) is not None


def bind(db: Session, principal: Principal | None, audit: AuditContext | None) -> None:
    """Tie a request's database session to its principal (visibility filter, creator grant)."""
    db.info[PRINCIPAL_KEY] = principal
    db.info[VISIBLE_KEY] = visible_patients(principal)
    db.info[AUDIT_KEY] = audit


def _after_flush(session: Session, _ctx: Any) -> None:
    if PRINCIPAL_KEY not in session.info:
        return
    created = [obj for obj in session.new if isinstance(obj, PatientRow)]
    if not created:
        return
    audit: AuditContext | None = session.info.get(AUDIT_KEY)
    if audit is not None:
        for p in created:
            audit.add_patient(p.id, p.code)
    principal: Principal | None = session.info[PRINCIPAL_KEY]
    if principal is not None and principal.kind == "user" and not principal.sees_all_patients:
        session.connection().execute(
            insert(PatientAccessRow),
            [{"user_id": principal.id, "patient_id": p.id, "granted_by": None} for p in created],
        )


def install() -> None:
    if not event.contains(Session, "after_flush", _after_flush):
        event.listen(Session, "after_flush", _after_flush)
