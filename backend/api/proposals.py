"""What to record next: proposals of threshold pairs and the stop rule (``backend.proposals``)."""

from __future__ import annotations

from fastapi import APIRouter, Request

from backend import proposals
from backend.api.deps import PatientDep, SessionDep
from backend.api.responses import errors
from backend.schemas import ProposalRequest, ProposalsOut

router = APIRouter(tags=["proposals"])


@router.post(
    "/patients/{patient_id}/proposals",
    response_model=ProposalsOut,
    responses=errors(404, 409, 422, 429),
)
def propose_next(
    patient: PatientDep, body: ProposalRequest, request: Request, db: SessionDep
) -> ProposalsOut:
    """The next threshold pairs to record for a task, the best so far, and whether to stop.

    At most two proposals are computed at once per caller (429 with Retry-After past
    that); the same evidence, count and seed are answered from the last computation."""
    principal = getattr(request.state, "principal", None)
    answer = proposals.proposals_for(
        patient,
        body.task,
        db=db,
        count=body.count,
        bounds=body.bounds.model_dump() if body.bounds else None,
        seed=body.seed,
        principal=getattr(principal, "actor", None),
    )
    return ProposalsOut.model_validate(answer.as_dict())
