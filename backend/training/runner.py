"""Running one job in a worker: claim the row, train, report, store the model in one transaction.

Everything a job does is written to its row: status, progress, metric series,
heartbeat, error. Cancellation is a flag on the row that the trainer polls
between steps; a row gone (its patient was deleted) stops it the same way. A
model row is written only when training finished and was healthy
(``models.train.TrainingUnhealthy`` ends the job ``failed`` with its reason).

A worker's "run job N" is a wake-up: ``run_next`` claims the queued job whose
requester is served least (fewest running, longest since their last start),
round-robin, with the same one conditional UPDATE as ``claim`` (ADR 0017).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import logging
import os
import socket
import threading
import time
from typing import Any, cast

from sqlalchemy import CursorResult, func, select, update
from sqlalchemy.orm import Session

from backend.db import Database, JobRow, ModelRow, PatientRow, utcnow
from backend.settings import Settings
from backend.training import dataset
from backend.training.cancel import PATIENT_DELETED
from models.config import MQFConfig
from models.objective import Objective

#: A claim that lost its candidate to another worker picks again, at most this often.
CLAIM_TRIES = 5

log = logging.getLogger("exotune.jobs")

#: Metric series points kept on the job row (older points are thinned out).
SERIES_POINTS = 400
#: Seconds between progress writes; the cancel flag is read as often.
REPORT_EVERY_S = 0.5
#: Training curve kept with the job; the fqe/ and watch/ keys exist for estimator=fqe (else None):
#: the evaluator's TD loss, and the mean pair value and validation TD error the stop rule watches.
SERIES_KEYS = (
    "losses/td",
    "q/mean",
    "q/target_mean",
    "fqe/td",
    "watch/fqe_value",
    "watch/fqe_td",
)


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class Heartbeat(threading.Thread):
    """Touches the job's heartbeat every ``interval`` seconds while the job runs in this process."""

    def __init__(self, db: Database, job_id: int, interval: float):
        super().__init__(daemon=True, name=f"heartbeat-{job_id}")
        self.db, self.job_id, self.interval = db, job_id, interval
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.wait(self.interval):
            try:
                with self.db.session() as s:
                    s.execute(
                        update(JobRow)
                        .where(JobRow.id == self.job_id, JobRow.status == "running")
                        .values(heartbeat_at=utcnow())
                    )
            except Exception as exc:  # noqa: BLE001 - a missed beat is retried; the reaper is lenient (4x)
                log.warning("heartbeat of job %s failed: %s", self.job_id, exc)

    def stop(self) -> None:
        self.stopped.set()


def claim(db: Database, job_id: int) -> bool:
    """queued -> running, atomically: a duplicate delivery of the same job does nothing."""
    with db.session() as s:
        return _claim(s, job_id)


def fair_candidate(s: Session) -> int | None:
    """The queued job to run next: of the requester with fewest running jobs, then longest
    since one of theirs last started (never first), their oldest; None if nothing is queued."""
    queued = s.execute(
        select(JobRow.id, JobRow.requested_by)
        .where(JobRow.status == "queued", JobRow.cancel_requested.is_(False))
        .order_by(JobRow.id)
    ).all()
    if not queued:
        return None
    running = dict(
        s.execute(
            select(JobRow.requested_by, func.count())
            .where(JobRow.status == "running")
            .group_by(JobRow.requested_by)
        ).all()
    )
    last_start = dict(
        s.execute(
            select(JobRow.requested_by, func.max(JobRow.started_at))
            .where(JobRow.started_at.is_not(None))
            .group_by(JobRow.requested_by)
        ).all()
    )
    first: dict[str | None, int] = {}
    for job_id, who in queued:
        first.setdefault(who, job_id)
    never = utcnow().replace(year=1)

    def served(who: str | None) -> tuple[int, dt.datetime, int]:
        started = last_start.get(who)
        if started is not None and started.tzinfo is None:  # SQLite hands back naive UTC
            started = started.replace(tzinfo=dt.UTC)
        return running.get(who, 0), started or never, first[who]

    return first[min(first, key=served)]


def claim_next(db: Database) -> int | None:
    """Claim the fairest queued job (``fair_candidate``); its id, or None if none is left.

    Another worker may take the candidate first: the conditional UPDATE then changes
    nothing and the next candidate is tried."""
    for _ in range(CLAIM_TRIES):
        with db.session() as s:
            job_id = fair_candidate(s)
            if job_id is None:
                return None
            if _claim(s, job_id):
                return job_id
    return None


def _claim(s: Session, job_id: int) -> bool:
    """The one conditional UPDATE: queued (and not cancelled) -> running."""
    now = utcnow()
    res = s.execute(
        update(JobRow)
        .where(JobRow.id == job_id, JobRow.status == "queued", JobRow.cancel_requested.is_(False))
        .values(
            status="running",
            started_at=now,
            heartbeat_at=now,
            worker=worker_name(),
            attempts=JobRow.attempts + 1,
            progress=0.0,
            steps_done=0,
            error=None,
        )
    )
    return cast(CursorResult, res).rowcount == 1


def _finish(
    db: Database, job_id: int, status: str, error: str | None = None, **values: Any
) -> None:
    with db.session() as s:
        s.execute(
            update(JobRow)
            .where(JobRow.id == job_id, JobRow.status == "running")
            .values(status=status, error=error, finished_at=utcnow(), **values)
        )


def _thin(series: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Keep every other point once the series is full: it always spans the whole run."""
    return series[::2] if len(series) >= SERIES_POINTS else series


def run_next(db: Database, settings: Settings, woken_by: int) -> str:
    """A worker's "run job ``woken_by``": run the fairest queued job (often another one)."""
    job_id = claim_next(db)
    if job_id is None:
        log.info("job %s woke the worker but nothing is queued: skipped", woken_by)
        return "skipped"
    if job_id != woken_by:
        log.info("job %s woke the worker; job %s is fairer and runs first", woken_by, job_id)
    return _run_claimed(db, settings, job_id)


def run_job(db: Database, settings: Settings, job_id: int) -> str:
    """Run job ``job_id`` to its end; returns the final status ("skipped" if not claimable)."""
    if not claim(db, job_id):
        log.info("job %s is not queued (already taken, cancelled or finished): skipped", job_id)
        return "skipped"
    return _run_claimed(db, settings, job_id)


def _run_claimed(db: Database, settings: Settings, job_id: int) -> str:
    beat = Heartbeat(db, job_id, settings.job_heartbeat_s)
    beat.start()
    try:
        return _train(db, settings, job_id)
    except _PatientGone:
        log.info("job %s cancelled: %s (its row went with the patient)", job_id, PATIENT_DELETED)
        return "cancelled"
    except Exception as exc:  # noqa: BLE001 - every failure ends the job with a readable error
        log.exception("job %s failed", job_id)
        _finish(db, job_id, "failed", f"{type(exc).__name__}: {exc}")
        return "failed"
    finally:
        beat.stop()


class _PatientGone(Exception):
    """The job's row went with its patient while it ran."""


def _train(db: Database, settings: Settings, job_id: int) -> str:
    from models.config import TORCH_THREADS_MAX

    with db.session() as s:
        job = s.get(JobRow, job_id)
        patient = s.get(PatientRow, job.patient_id) if job is not None else None
        if job is None or patient is None:
            raise _PatientGone
        # the worker's setting, within the training limit (models.config)
        threads = min(settings.torch_threads, TORCH_THREADS_MAX)
        config = MQFConfig.from_overrides({"torch_threads": threads, **job.config})
        episodes = dataset.training_set(
            patient, job.task, db=s, session_ids=job.session_ids, since=job.since
        )
        data_hash = dataset.fingerprint(patient.id, job.task, db=s)
        scope, task, patient_id = job.scope, job.task, patient.id

    last_check = [0.0]
    cancelled = [False]
    gone = [False]

    def should_stop() -> bool:
        now = time.monotonic()
        if now - last_check[0] >= REPORT_EVERY_S:
            last_check[0] = now
            with db.session() as s:
                flag = s.scalar(select(JobRow.cancel_requested).where(JobRow.id == job_id))
            gone[0] = flag is None
            cancelled[0] = bool(flag) or gone[0]
        return cancelled[0]

    from models.train import TrainingUnhealthy, iter_fit  # torch: only where training runs

    run = iter_fit(episodes, config, task=task, should_stop=should_stop)
    series: list[dict[str, Any]] = []
    last_write = 0.0
    step = 0
    latest: dict[str, Any] = {}
    try:
        for step, metrics in run:
            latest = metrics
            series = _thin(series + [{"step": step, **{k: metrics.get(k) for k in SERIES_KEYS}}])
            now = time.monotonic()
            if now - last_write >= REPORT_EVERY_S:
                last_write = now
                _progress(db, job_id, step, config.max_steps, latest, series)
    except TrainingUnhealthy as exc:  # diverged: no model, the reason in words on the job
        series = _thin(
            series + [{"step": exc.step, **{k: exc.metrics.get(k) for k in SERIES_KEYS}}]
        )
        _finish(
            db,
            job_id,
            "failed",
            str(exc),
            steps_done=exc.step,
            metrics={"latest": _scalars(exc.metrics), "series": series},
        )
        log.warning("job %s failed: %s", job_id, exc)
        return "failed"
    if cancelled[0] or should_stop():
        if gone[0]:
            raise _PatientGone
        _finish(
            db,
            job_id,
            "cancelled",
            None,
            steps_done=step,
            metrics={"latest": _scalars(latest), "series": series},
        )
        log.info("job %s cancelled at step %s", job_id, step)
        return "cancelled"

    try:
        model = run.finish()
    except TrainingUnhealthy as exc:  # the offline evaluation is not usable
        _finish(
            db,
            job_id,
            "failed",
            str(exc),
            steps_done=step,
            metrics={"latest": _scalars(latest), "series": series},
        )
        log.warning("job %s failed: %s", job_id, exc)
        return "failed"
    blob = model.to_bytes()
    manifest = model.manifest
    recommendation, objectives = _estimates(db, patient_id, manifest)
    _guard(recommendation, episodes, objectives)
    dataset_info = {**manifest["dataset"], "patient_data_sha256": data_hash}
    metrics = {
        "latest": _scalars(latest),
        "series": series,
        "training": manifest.get("training", {}),
    }
    # One transaction: the job's success and the model row, or neither. The job first: if it
    # is no longer running (reaped, cancelled, or gone with its patient) no model is added.
    with db.session() as s:
        res = s.execute(
            update(JobRow)
            .where(JobRow.id == job_id, JobRow.status == "running")
            .values(
                status="succeeded",
                finished_at=utcnow(),
                progress=1.0,
                steps_done=step,
                metrics=metrics,
            )
        )
        if cast(CursorResult, res).rowcount != 1:
            s.rollback()
            if s.get(JobRow, job_id) is None:
                raise _PatientGone
            log.warning(
                "job %s was no longer running when it finished; its model is discarded", job_id
            )
            return "discarded"
        row = ModelRow(
            patient_id=patient_id,
            job_id=job_id,
            scope=scope,
            task=task,
            tasks=manifest["tasks"],
            config=manifest["config"],
            reward=manifest["reward"],
            dataset=dataset_info,
            metrics=manifest.get("metrics", {}) | {"training": manifest.get("training", {})},
            evaluation=manifest.get("evaluation", {}),
            recommendation=recommendation,
            versions=manifest.get("versions", {}),
            artifact=blob,
            artifact_sha256=hashlib.sha256(blob).hexdigest(),
        )
        s.add(row)
        s.flush()  # the row's id, for the guard's answers
        row.recommendation = {
            t: {**r, "dynamic": {**r["dynamic"], "model_id": row.id}}
            if isinstance(r, dict) and isinstance(r.get("dynamic"), dict)
            else r
            for t, r in recommendation.items()
        }
    log.info("job %s succeeded at step %s", job_id, step)
    return "succeeded"


def _estimates(
    db: Database, patient_id: int, manifest: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Objective]]:
    """Per task, what the model recommends: the estimator's answer on the data now
    (``backend.recommendations``), the MQF's own pair kept under ``mqf``; the MQF's alone
    where the estimator cannot answer. Also each answered task's objective (the guard
    values changes on it too)."""
    from backend.errors import DomainError
    from backend.recommendations.answer import stored_recommendation
    from backend.recommendations.objective import objective_of

    mqf = manifest.get("recommendations", {})
    out: dict[str, Any] = {}
    objectives: dict[str, Objective] = {}
    with db.session() as s:
        patient = s.get(PatientRow, patient_id)
        if patient is None:  # deleted since training began: the job went with it
            raise _PatientGone
        for task in manifest["tasks"]:
            try:
                out[task] = stored_recommendation(patient, task, db=s)
                objectives[task] = objective_of(patient, task, db=s)[0]
            except (DomainError, ValueError) as exc:
                log.warning("no estimate for task %s of patient %s: %s", task, patient_id, exc)
                if task in mqf:
                    out[task] = mqf[task]
                continue
            if task in mqf:
                out[task]["mqf"] = mqf[task]
    return out, objectives


def _guard(
    recommendation: dict[str, Any], episodes: list[Any], objectives: dict[str, Objective]
) -> None:
    """Each task's guard decision against the pair the card shows (``models.guard.decide``):
    ``recommendation[task]["dynamic"]`` (``model_id`` is added once the row has its id).

    The held pair is the recommendation's when it was recorded, else the nearest recorded
    pair (``held_pair`` says which was valued). A change is valued on the clinical reward
    and on the task's objective (the default where the estimator did not answer)."""
    from models.guard import decide, not_valued
    from models.ope import OPEError, objective_table, phase_table
    from models.rewards import RewardSpec

    spec = RewardSpec.make("clinical")
    for task, rec in recommendation.items():
        if not isinstance(rec, dict) or "biceps_threshold" not in rec:
            continue
        eps = [e for e in episodes if str(e.task) == task]
        pair = (float(rec["biceps_threshold"]), float(rec["triceps_threshold"]))
        try:
            table = phase_table(eps, spec)
            scored = objective_table(eps, objectives.get(task) or Objective.make())
            near = min(
                table.recorded(), key=lambda p: (p[0] - pair[0]) ** 2 + (p[1] - pair[1]) ** 2
            )
            rec["dynamic"] = decide(table, near, objective=scored)
        except OPEError as exc:
            rec["dynamic"] = not_valued(pair, str(exc))


def _scalars(metrics: dict[str, Any]) -> dict[str, Any]:
    return {
        k: v for k, v in metrics.items() if isinstance(v, int | float | bool | str) or v is None
    }


def _progress(
    db: Database,
    job_id: int,
    step: int,
    max_steps: int,
    latest: dict[str, Any],
    series: list[dict[str, Any]],
) -> None:
    with db.session() as s:
        s.execute(
            update(JobRow)
            .where(JobRow.id == job_id, JobRow.status == "running")
            .values(
                steps_done=step,
                progress=min(step / max(max_steps, 1), 1.0),
                heartbeat_at=utcnow(),
                metrics={"latest": _scalars(latest), "series": series},
            )
        )
