"""Use cases on training jobs (every function takes ``db=`` keyword-only).

What a job trains on is ``backend.training.dataset``; the models it leaves, their
recommendations and the applied settings are ``backend.training.registry``.

A job is created (row committed) first and enqueued after: a failed enqueue
leaves the job visibly queued, and the reaper sends it again. One requester may
have at most ``Settings.jobs_per_requester`` jobs queued or running (429 past it),
and the workers take queued jobs round-robin by requester (``runner.claim_next``;
ADR 0017). Deleting a patient cancels its jobs first (``cancel_patient_jobs``).
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from backend import rows
from backend.db import JOB_FINAL, EpisodeRow, JobRow, PatientRow, utcnow
from backend.errors import Busy, Conflict, Invalid
from backend.settings import Settings
from backend.training import dataset
from models.config import ConfigError, MQFConfig

log = logging.getLogger("exotune.jobs")

#: Seconds a requester over the job limit is told to wait (``Retry-After``): about the
#: time the shipped defaults take to train one task's model (docs/benchmarks.md).
RETRY_AFTER_S = 60
#: The error a job of a deleted patient ends with (the runner's log; the row goes with the patient).


# --- lookups -----------------------------------------------------------------------------------


def get_job(job_id: int, *, db: Session) -> JobRow:
    """The job, or a 404."""
    return rows.get_or_404(JobRow, job_id, "job", db=db)


def get_all_jobs(
    patient: PatientRow, *, db: Session, limit: int = 50, offset: int = 0
) -> tuple[list[JobRow], int]:
    return rows.page(
        select(JobRow).where(JobRow.patient_id == patient.id),
        JobRow.id.desc(),
        db=db,
        limit=limit,
        offset=offset,
    )


def parse_config(overrides: dict[str, Any]) -> MQFConfig:
    try:
        return MQFConfig.from_overrides(overrides)
    except ConfigError as exc:
        raise Invalid(str(exc), column=f"config.{exc.key}", code="invalid_config") from exc
    except (TypeError, ValueError) as exc:
        raise Invalid(str(exc), column="config", code="invalid_config") from exc


# --- jobs --------------------------------------------------------------------------------------


def create_jobs(
    patient: PatientRow,
    scope: str,
    overrides: dict[str, Any],
    *,
    db: Session,
    session_ids: Sequence[int] | None = None,
    since: dt.date | None = None,
    requested_by: str | None = None,
    limit: int | None = None,
) -> list[JobRow]:
    """Validate everything a worker would trip over, then add queued job rows (caller commits).

    ``limit``: the most jobs ``requested_by`` may have queued or running, these included
    (``Settings.jobs_per_requester``); past it a 429 with ``Retry-After``.
    """
    config = parse_config(overrides)
    plans = dataset.plan(patient, scope, db=db)
    if limit is not None and requested_by is not None:
        check_job_limit(requested_by, len(plans), limit, db=db)
    if session_ids is not None:
        owned = set(
            db.scalars(select(EpisodeRow.session_id).where(EpisodeRow.patient_id == patient.id))
        )
        missing = sorted(set(session_ids) - owned)
        if missing:
            raise Invalid(
                f"sessions {missing} are not sessions of patient {patient.code}", column="sessions"
            )
    jobs = []
    for plan in plans:
        dataset.training_set(patient, plan.task, db=db, session_ids=session_ids, since=since)
        jobs.append(
            JobRow(
                patient_id=patient.id,
                scope=plan.name,
                task=plan.task,
                status="queued",
                config=dict(overrides),
                session_ids=list(session_ids) if session_ids is not None else None,
                since=since,
                requested_by=requested_by,
                max_steps=config.max_steps,
                metrics={},
            )
        )
    db.add_all(jobs)
    db.flush()
    return jobs


def active_jobs(requested_by: str, *, db: Session) -> int:
    """How many jobs ``requested_by`` has queued or running."""
    return int(
        db.scalar(
            select(func.count())
            .select_from(JobRow)
            .where(JobRow.requested_by == requested_by, JobRow.status.in_(("queued", "running")))
        )
        or 0
    )


def check_job_limit(requested_by: str, adding: int, limit: int, *, db: Session) -> None:
    """A 429 naming the limit when ``adding`` more jobs would take ``requested_by`` past it."""
    active = active_jobs(requested_by, db=db)
    if active + adding > limit:
        raise Busy(
            f"at most {limit} training jobs may be queued or running per requester "
            f"(EXOTUNE_JOBS_PER_REQUESTER); you have {active} and this request adds {adding}: "
            f"wait for one to finish or cancel one, then try again",
            column="scope",
            retry_after=RETRY_AFTER_S,
            code="too_many_jobs",
        )


def enqueue(settings: Settings, job_ids: Sequence[int], *, db_factory) -> None:  # noqa: ANN001
    """Send "run job N" for committed jobs; a failure leaves them queued for the reaper."""
    from backend.training.engine import send_run_job

    for job_id in job_ids:
        try:
            send_run_job(settings, job_id)
        except Exception as exc:  # noqa: BLE001 - any broker failure: the reaper will retry
            log.warning(
                "enqueue of job %s failed (%s: %s); the reaper will send it",
                job_id,
                type(exc).__name__,
                exc,
            )
            continue
        with db_factory() as s:
            s.execute(
                update(JobRow)
                .where(JobRow.id == job_id, JobRow.status == "queued")
                .values(enqueued_at=utcnow())
            )


def cancel_job(job: JobRow, *, db: Session) -> JobRow:
    """Cancel: a queued job ends at once; a running one stops at the trainer's next check."""
    if job.status in JOB_FINAL:
        raise Conflict(f"job {job.id} already {job.status}")
    if job.status == "queued":
        job.status, job.finished_at, job.cancel_requested = "cancelled", utcnow(), True
    else:
        job.cancel_requested = True
    db.flush()
    return job
