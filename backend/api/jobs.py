"""Training jobs: start (202), read, list, cancel. The web process never trains."""

from __future__ import annotations

from fastapi import APIRouter, Request, status
from sqlalchemy.orm import Session

from backend.api.deps import JobDep, PageDep, PatientDep, SessionDep, SettingsDep
from backend.api.responses import errors, from_row
from backend.auth.principal import actor_names
from backend.db import JobRow
from backend.errors import ErrorResponse
from backend.schemas import JobOut, JobRef, JobsCreated, Page, TrainRequest
from backend.training import registry
from backend.training import service as jobs

router = APIRouter(tags=["jobs"])


def job_out(rows: list[JobRow], *, db: Session) -> list[JobOut]:
    """The jobs as answered, each with the id of the model it made and the display name of
    who asked for it (one query each for all)."""
    model_ids = registry.model_ids_of_jobs([j.id for j in rows], db=db)
    names = actor_names((j.requested_by for j in rows), db=db)
    return [
        from_row(
            JobOut,
            j,
            model_id=model_ids.get(j.id),
            requested_by_name=names.get(j.requested_by or "", j.requested_by),
        )
        for j in rows
    ]


@router.post(
    "/patients/{patient_id}/models",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobsCreated,
    responses={
        **errors(404, 422),
        429: {
            "model": ErrorResponse,
            "description": "The requester already has EXOTUNE_JOBS_PER_REQUESTER jobs queued "
            "or running: wait Retry-After s, or cancel one",
            "headers": {
                "Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}
            },
        },
    },
)
def start_training(
    patient: PatientDep, body: TrainRequest, request: Request, db: SessionDep, settings: SettingsDep
) -> JobsCreated:
    """Queue training of a task's model, the combined model, or all of them.

    Every setting has the bounds its schema states (the caps are what one job may ask of
    the 2-core machine), and the run's estimated work is bounded too; past a bound: 422
    naming the setting (``config.<name>``). Queued jobs run round-robin by requester."""
    principal = getattr(request.state, "principal", None)
    created = jobs.create_jobs(
        patient,
        body.scope,
        body.config,
        db=db,
        session_ids=body.sessions,
        since=body.since,
        requested_by=getattr(principal, "actor", None),
        limit=settings.jobs_per_requester,
    )
    db.commit()  # enqueue only after the rows are committed
    jobs.enqueue(settings, [j.id for j in created], db_factory=request.app.state.db.session)
    return JobsCreated(jobs=[JobRef.model_validate(j) for j in created])


@router.get("/jobs/{job_id}", response_model=JobOut, responses=errors(404, 422))
def get_job(job: JobDep, db: SessionDep) -> JobOut:
    """A job's status, progress, metric series and error."""
    return job_out([job], db=db)[0]


@router.get("/patients/{patient_id}/jobs", response_model=Page[JobOut], responses=errors(404, 422))
def list_jobs(patient: PatientDep, db: SessionDep, page: PageDep) -> Page[JobOut]:
    """A patient's training jobs, newest first."""
    rows, total = jobs.get_all_jobs(patient, db=db, limit=page.limit, offset=page.offset)
    return Page(items=job_out(rows, db=db), total=total)


@router.post("/jobs/{job_id}/cancel", response_model=JobOut, responses=errors(404, 409, 422))
def cancel_job(job: JobDep, db: SessionDep) -> JobOut:
    """Cancel a queued or running job (a running one stops at its next step)."""
    jobs.cancel_job(job, db=db)
    return job_out([job], db=db)[0]
