"""Patients: create, list, read, update, delete."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Response, status
from sqlalchemy.orm import Session

from backend import patients
from backend.api.deps import PageDep, PatientDep, SessionDep
from backend.api.responses import errors, from_row
from backend.db import PatientRow
from backend.errors import ErrorResponse
from backend.schemas import Page, PatientCreate, PatientOut, PatientUpdate

router = APIRouter(prefix="/patients", tags=["patients"])

#: The 409 of create and rename: the code, or a look-alike of it, is taken (ADR 0004, 0016).
CODE_TAKEN: dict[int | str, dict[str, Any]] = {
    409: {
        "model": ErrorResponse,
        "description": (
            "a patient the caller can see has this code (`conflict`) or a code that looks "
            "like it (`confusable`: the same Unicode UTS #39 confusable skeleton, e.g. Latin "
            "`P-A` and Cyrillic `Р-А`, or `P-OO1` and `P-001`); the message names that "
            "patient's code and id. Codes only other users' patients have are free."
        ),
    }
}


def _out(rows: list[PatientRow], *, db: Session) -> list[PatientOut]:
    """The patients as answered, with their session and episode counts and tasks."""
    stats = patients.patient_stats([p.id for p in rows], db=db)
    return [from_row(PatientOut, p, **vars(stats[p.id])) for p in rows]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=PatientOut,
    responses={**errors(422), **CODE_TAKEN},
)
def create_patient(body: PatientCreate, db: SessionDep) -> PatientOut:
    """Create a patient identified by a pseudonymous code, stored in Unicode NFC."""
    p = patients.create_patient(body.code, body.notes, db=db)
    return _out([p], db=db)[0]


@router.get("", response_model=Page[PatientOut], responses=errors(422))
def list_patients(
    db: SessionDep,
    page: PageDep,
    q: Annotated[str | None, Query(max_length=64, description="code contains")] = None,
) -> Page[PatientOut]:
    """List patients, optionally those whose code contains ``q``."""
    rows, total = patients.get_all_patients(db=db, limit=page.limit, offset=page.offset, q=q)
    return Page(items=_out(rows, db=db), total=total)


@router.get("/{patient_id}", response_model=PatientOut, responses=errors(404, 422))
def get_patient(patient: PatientDep, db: SessionDep) -> PatientOut:
    """Read one patient with session and episode counts and its tasks."""
    return _out([patient], db=db)[0]


@router.patch(
    "/{patient_id}", response_model=PatientOut, responses={**errors(404, 422), **CODE_TAKEN}
)
def update_patient(patient: PatientDep, body: PatientUpdate, db: SessionDep) -> PatientOut:
    """Change a patient's code (NFC; not to a look-alike of another's), notes or device (the
    arm its MyoPro is fitted to and its serial number). Only the fields sent change; null
    clears notes, side or serial."""
    patients.update_patient(
        patient,
        db=db,
        code=body.code,
        notes=body.notes,
        device_side=body.device_side,
        device_serial=body.device_serial,
        fields=body.model_fields_set,
    )
    return _out([patient], db=db)[0]


@router.delete("/{patient_id}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404, 422))
def delete_patient(patient: PatientDep, db: SessionDep) -> Response:
    """Delete a patient with all their sessions."""
    patients.delete_patient(patient, db=db)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
