"""Running one job in a worker: claim the row, train, report, store the model in one transaction.

Everything a job does is written to its row: status, progress, metric series,
heartbeat, error. Cancellation is a flag on the row that the trainer polls
between steps. A model row is written only when training finished.
"""

from __future__ import annotations

import hashlib
import logging
import os
import socket
import threading
import time
from typing import Any, cast

from sqlalchemy import CursorResult, select, update

from backend.db import Database, Job, Model, Patient, utcnow
from backend.jobs import dataset
from backend.settings import Settings
from models.config import MQFConfig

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
                        update(Job)
                        .where(Job.id == self.job_id, Job.status == "running")
                        .values(heartbeat_at=utcnow())
                    )
            except Exception as exc:  # noqa: BLE001 - a missed beat is retried; the reaper is lenient (4x)
                log.warning("heartbeat of job %s failed: %s", self.job_id, exc)

    def stop(self) -> None:
        self.stopped.set()


def claim(db: Database, job_id: int) -> bool:
    """queued -> running, atomically: a duplicate delivery of the same job does nothing."""
    now = utcnow()
    with db.session() as s:
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == "queued", Job.cancel_requested.is_(False))
            .values(
                status="running",
                started_at=now,
                heartbeat_at=now,
                worker=worker_name(),
                attempts=Job.attempts + 1,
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
            update(Job)
            .where(Job.id == job_id, Job.status == "running")
            .values(status=status, error=error, finished_at=utcnow(), **values)
        )


def _thin(series: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Keep every other point once the series is full: it always spans the whole run."""
    return series[::2] if len(series) >= SERIES_POINTS else series


def run_job(db: Database, settings: Settings, job_id: int) -> str:
    """Run job ``job_id`` to its end; returns the final status ("skipped" if not claimable)."""
    if not claim(db, job_id):
        log.info("job %s is not queued (already taken, cancelled or finished): skipped", job_id)
        return "skipped"
    beat = Heartbeat(db, job_id, settings.job_heartbeat_s)
    beat.start()
    try:
        return _train(db, settings, job_id)
    except Exception as exc:  # noqa: BLE001 - every failure ends the job with a readable error
        log.exception("job %s failed", job_id)
        _finish(db, job_id, "failed", f"{type(exc).__name__}: {exc}")
        return "failed"
    finally:
        beat.stop()


def _train(db: Database, settings: Settings, job_id: int) -> str:
    with db.session() as s:
        job = s.get(Job, job_id)
        assert job is not None
        patient = s.get(Patient, job.patient_id)
        assert patient is not None
        overrides = {"torch_threads": settings.torch_threads, **job.config}
        config = MQFConfig.from_overrides(overrides)
        episodes = dataset.training_set(
            patient, job.task, db=s, session_ids=job.session_ids, since=job.since
        )
        data_hash = dataset.fingerprint(patient.id, job.task, db=s)
        scope, task, patient_id = job.scope, job.task, patient.id

    last_check = [0.0]
    cancelled = [False]

    def should_stop() -> bool:
        now = time.monotonic()
        if now - last_check[0] >= REPORT_EVERY_S:
            last_check[0] = now
            with db.session() as s:
                cancelled[0] = bool(s.scalar(select(Job.cancel_requested).where(Job.id == job_id)))
        return cancelled[0]

    from models.train import iter_fit  # torch: only where training runs, not in the web process

    run = iter_fit(episodes, config, task=task, should_stop=should_stop)
    series: list[dict[str, Any]] = []
    last_write = 0.0
    step = 0
    latest: dict[str, Any] = {}
    for step, metrics in run:
        latest = metrics
        series = _thin(series + [{"step": step, **{k: metrics.get(k) for k in SERIES_KEYS}}])
        now = time.monotonic()
        if now - last_write >= REPORT_EVERY_S:
            last_write = now
            _progress(db, job_id, step, config.max_steps, latest, series)
    if cancelled[0] or should_stop():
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

    model = run.finish()
    blob = model.to_bytes()
    manifest = model.manifest
    recommendation = _estimates(db, patient_id, manifest)
    dataset_info = {**manifest["dataset"], "patient_data_sha256": data_hash}
    metrics = {
        "latest": _scalars(latest),
        "series": series,
        "training": manifest.get("training", {}),
    }
    # One transaction: the model row and the job's success, or neither.
    with db.session() as s:
        row = Model(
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
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == "running")
            .values(
                status="succeeded",
                finished_at=utcnow(),
                progress=1.0,
                steps_done=step,
                metrics=metrics,
            )
        )
        if (
            cast(CursorResult, res).rowcount != 1
        ):  # reaped or cancelled meanwhile: the model must not appear
            s.rollback()
            log.warning(
                "job %s was no longer running when it finished; its model is discarded", job_id
            )
            return "discarded"
    log.info("job %s succeeded at step %s", job_id, step)
    return "succeeded"


def _estimates(db: Database, patient_id: int, manifest: dict[str, Any]) -> dict[str, Any]:
    """Per task, what the model recommends: the estimator's answer on the data now
    (``backend.recommendations``), the MQF's own pair kept under ``mqf``; the MQF's alone
    where the estimator cannot answer."""
    from backend.errors import DomainError
    from backend.recommendations.answer import stored_recommendation

    mqf = manifest.get("recommendations", {})
    out: dict[str, Any] = {}
    with db.session() as s:
        patient = s.get(Patient, patient_id)
        assert patient is not None  # the job's patient: deleting it cascades to the job
        for task in manifest["tasks"]:
            try:
                out[task] = stored_recommendation(patient, task, db=s)
            except (DomainError, ValueError) as exc:
                log.warning("no estimate for task %s of patient %s: %s", task, patient_id, exc)
                if task in mqf:
                    out[task] = mqf[task]
                continue
            if task in mqf:
                out[task]["mqf"] = mqf[task]
    return out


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
            update(Job)
            .where(Job.id == job_id, Job.status == "running")
            .values(
                steps_done=step,
                progress=min(step / max(max_steps, 1), 1.0),
                heartbeat_at=utcnow(),
                metrics={"latest": _scalars(latest), "series": series},
            )
        )
