"""What the patient felt: preferences between two recorded threshold pairs of a task."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response, status

from backend import preferences, sessions
from backend.api.analysis import TaskQuery
from backend.api.deps import PageDep, PatientDep, SessionDep
from backend.api.responses import errors
from backend.db import PreferenceRow
from backend.schemas import MAX_ID, Page, PreferenceCreate, PreferenceOut

router = APIRouter(tags=["preferences"])


def _out(row: PreferenceRow) -> PreferenceOut:
    return PreferenceOut(
        id=row.id,
        patient_id=row.patient_id,
        task=row.task,
        better=(row.better_biceps, row.better_triceps),
        worse=(row.worse_biceps, row.worse_triceps),
        same=row.same,
        note=row.note,
        created_by=row.created_by,
        created_by_name=row.created_by_name,
        created_at=row.created_at,
    )


@router.post(
    "/patients/{patient_id}/preferences",
    status_code=status.HTTP_201_CREATED,
    response_model=PreferenceOut,
    responses=errors(404, 422),
)
def record_preference(
    patient: PatientDep, body: PreferenceCreate, request: Request, db: SessionDep
) -> PreferenceOut:
    """Record which of two recorded pairs of a task felt better (or about the same).

    Both pairs must be recorded for the task and differ (422 naming ``worse`` otherwise;
    404 naming the pair never recorded). It enters the task's recommendation and proposals."""
    task = sessions.resolve_task(patient, body.task.strip(), db=db)
    principal = getattr(request.state, "principal", None)
    row = preferences.record_preference(
        patient,
        task,
        body.better,
        body.worse,
        same=body.same,
        note=body.note,
        db=db,
        created_by=getattr(principal, "actor", None),
        created_by_name=getattr(principal, "name", None),
    )
    return _out(row)


@router.get(
    "/patients/{patient_id}/preferences",
    response_model=Page[PreferenceOut],
    responses=errors(404, 422),
)
def list_preferences(
    patient: PatientDep, db: SessionDep, page: PageDep, task: TaskQuery = None
) -> Page[PreferenceOut]:
    """A patient's preferences, newest first: which pair felt better, who recorded it, when."""
    found, total = preferences.list_preferences(
        patient, db=db, task=task, limit=page.limit, offset=page.offset
    )
    return Page(items=[_out(r) for r in found], total=total)


@router.delete(
    "/patients/{patient_id}/preferences/{preference_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=errors(404, 422),
)
def delete_preference(
    patient: PatientDep,
    preference_id: Annotated[int, Path(ge=1, le=MAX_ID)],
    db: SessionDep,
) -> Response:
    """Delete one of the patient's preferences (the recommendation no longer counts it)."""
    preferences.delete_preference(patient, preference_id, db=db)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
