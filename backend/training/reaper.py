"""The reaper: no job stays "running" without a live worker, none stays queued unsent.

It runs in ``serve`` and in every ``worker``; its updates are conditional, so
several reapers at once do no harm.

- A running job whose heartbeat is older than 4x ``JOB_HEARTBEAT_S`` lost its
  worker: the first time it is re-queued (and sent again), after that it fails.
- A queued job never sent (the enqueue failed), or sent long ago and still not
  taken (the embedded transport can drop or lose messages), is sent again; the
  worker's atomic claim makes a duplicate delivery harmless.
"""

from __future__ import annotations

import datetime as dt
import logging
import threading
from collections.abc import Callable
from typing import cast

from sqlalchemy import CursorResult, or_, select, update

from backend.db import Database, JobRow, utcnow
from backend.settings import Settings

log = logging.getLogger("exotune.jobs")

MAX_ATTEMPTS = 2  # the first run and one re-run after a lost worker


def reap_once(
    db: Database, settings: Settings, send: Callable[[int], None]
) -> dict[str, list[int]]:
    """One pass; returns the job ids it re-queued, failed and (re)sent."""
    now = utcnow()
    lost_before = now - dt.timedelta(seconds=4 * settings.job_heartbeat_s)
    resend_before = now - dt.timedelta(seconds=max(4 * settings.job_heartbeat_s, 5.0))
    requeued: list[int] = []
    failed: list[int] = []
    sent: list[int] = []
    with db.session() as s:
        lost = s.execute(
            select(JobRow.id, JobRow.attempts).where(
                JobRow.status == "running", JobRow.heartbeat_at < lost_before
            )
        ).all()
        for job_id, attempts in lost:
            settled: dict[str, object]
            if attempts < MAX_ATTEMPTS:
                settled = dict(
                    status="queued",
                    enqueued_at=None,
                    started_at=None,
                    worker=None,
                    error=f"the worker was lost; re-queued (attempt {attempts + 1} of {MAX_ATTEMPTS})",
                )
            else:
                settled = dict(
                    status="failed",
                    finished_at=now,
                    error=f"the worker stopped responding (no heartbeat for {4 * settings.job_heartbeat_s:g} s) "
                    f"on {attempts} attempts; start the training again",
                )
            # conditional: another reaper (or the worker's own finish) may have settled it
            res = s.execute(
                update(JobRow)
                .where(
                    JobRow.id == job_id,
                    JobRow.status == "running",
                    JobRow.heartbeat_at < lost_before,
                )
                .values(**settled)
            )
            if cast(CursorResult, res).rowcount:
                (requeued if settled["status"] == "queued" else failed).append(job_id)
        stuck = list(
            s.scalars(
                select(JobRow.id).where(
                    JobRow.status == "queued",
                    JobRow.cancel_requested.is_(False),
                    or_(JobRow.enqueued_at.is_(None), JobRow.enqueued_at < resend_before),
                )
            )
        )
    for job_id in stuck:
        try:
            send(job_id)
        except Exception as exc:  # noqa: BLE001 - the broker is down: try again next pass
            log.warning("reaper could not send job %s: %s", job_id, exc)
            continue
        with db.session() as s:
            s.execute(
                update(JobRow)
                .where(JobRow.id == job_id, JobRow.status == "queued")
                .values(enqueued_at=utcnow())
            )
        sent.append(job_id)
    for job_id in requeued:
        log.warning("job %s lost its worker: re-queued", job_id)
    for job_id in failed:
        log.warning("job %s lost its worker again: failed", job_id)
    return {"requeued": requeued, "failed": failed, "sent": sent}


class Reaper(threading.Thread):
    """Runs ``reap_once`` every ``interval`` seconds until stopped."""

    def __init__(self, db: Database, settings: Settings, interval: float | None = None):
        super().__init__(daemon=True, name="exotune-reaper")
        from backend.training.engine import send_run_job

        self.db, self.settings = db, settings
        self.interval = (
            interval if interval is not None else max(min(settings.job_heartbeat_s, 5.0), 0.2)
        )
        self.send = lambda job_id: send_run_job(settings, job_id)
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.wait(self.interval):
            try:
                reap_once(self.db, self.settings, self.send)
            except Exception as exc:  # noqa: BLE001 - e.g. database locked for a moment
                log.warning("reaper pass failed: %s", exc)

    def stop(self) -> None:
        self.stopped.set()
