"""What to record next: proposals of threshold pairs and the stop rule (``backend.proposals``)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from pydantic import AfterValidator

from backend import proposals, rounds
from backend.api.deps import PatientDep, SessionDep, SettingsDep
from backend.api.responses import errors
from backend.labels import check_task
from backend.schemas import FittingRounds, ProposalRequest, ProposalsOut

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


@router.get(
    "/patients/{patient_id}/rounds",
    response_model=FittingRounds,
    responses=errors(404, 409, 422, 429),
)
def fitting_rounds(
    patient: PatientDep,
    request: Request,
    db: SessionDep,
    settings: SettingsDep,
    task: Annotated[
        str,
        Query(min_length=1, max_length=64, description="the task label, e.g. vertical"),
        AfterValidator(check_task),
    ],
) -> FittingRounds:
    """The fitting's rounds so far for a task: the pairs each round recorded, the best so far
    and the stop rule after it (an empty list before any episode).

    A round is the task's sessions uploaded together: a new one starts at an upload more
    than ``round_gap_s`` seconds after the one before it (the ``EXOTUNE_ROUND_GAP_S``
    setting). Each round replays the proposals answer on the episodes uploaded until its
    end; counted with the caller's proposals (429 with Retry-After past two at once)."""
    from models.proposals import STOP_REGRET

    principal = getattr(request.state, "principal", None)
    found = rounds.rounds_for(
        patient,
        task,
        db=db,
        gap_s=settings.round_gap_s,
        principal=getattr(principal, "actor", None),
    )
    return FittingRounds.model_validate(
        {
            "task": task,
            "round_gap_s": settings.round_gap_s,
            "stop_regret": STOP_REGRET,
            "rounds": [r.as_dict() for r in found],
        }
    )
