"""The clinical objective per patient and task: read (with the presets and metrics) and set."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request

from backend.api.deps import PatientDep, SessionDep
from backend.api.responses import errors
from backend.recommendations import objective
from backend.schemas import ObjectiveIn, ObjectiveOut

# Read with the recommendations it shapes; setting it is a model write (design: models:write).
router = APIRouter(tags=["recommendations"])


@router.get(
    "/patients/{patient_id}/objective", response_model=ObjectiveOut, responses=errors(404, 422)
)
def get_objective(
    patient: PatientDep,
    db: SessionDep,
    task: Annotated[str, Query(min_length=1, max_length=64)],
) -> ObjectiveOut:
    """The objective recommendations use for a task (the stored one, else the default)."""
    return ObjectiveOut(**objective.objective_answer(patient, task, db=db))


@router.put(
    "/patients/{patient_id}/objective", response_model=ObjectiveOut, responses=errors(404, 422)
)
def put_objective(
    patient: PatientDep, body: ObjectiveIn, request: Request, db: SessionDep
) -> ObjectiveOut:
    """Set a task's objective: a preset or custom weights, and the threshold bounds."""
    principal = getattr(request.state, "principal", None)
    objective.set_objective(
        patient,
        body.task,
        db=db,
        preset=body.preset,
        weights=body.weights,
        rating_weight=body.rating_weight,
        bounds=body.bounds,
        updated_by=getattr(principal, "actor", None),
    )
    return ObjectiveOut(**objective.objective_answer(patient, body.task, db=db))
