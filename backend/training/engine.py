"""The Celery application: one engine, two brokers (embedded SQLite file or Redis).

Celery only carries "run job N"; the job row is the truth. Tasks are
acknowledged late so that with Redis a lost worker's message is redelivered;
the embedded SQLAlchemy transport cannot do that (nor revoke), which is why the
reaper exists (``backend/training/reaper.py``).
"""

from __future__ import annotations

import logging
import sqlite3
from functools import lru_cache
from pathlib import Path

from celery import Celery

from backend.settings import Settings

log = logging.getLogger("exotune.jobs")
RUN_JOB = "exotune.run_job"


def make_celery(url: str, queue: str = "exotune") -> Celery:
    """A Celery app for the broker at ``url``; results are not stored (the job row is)."""
    # A publish that cannot reach the broker fails fast instead of hanging the request;
    # the job stays queued and the reaper re-sends it.
    transport: dict = {
        "max_retries": 1,
        "interval_start": 0,
        "interval_step": 0.2,
        "interval_max": 0.5,
    }
    if url.startswith("sqla+sqlite:///"):
        prepare_sqlite_broker(Path(url.removeprefix("sqla+sqlite:///")))
        # kombu hands the remaining options to create_engine: a busy timeout for sqlite3.
        transport["connect_args"] = {"timeout": 30}
    app = Celery("exotune", broker=url, set_as_current=False)
    app.conf.update(
        task_default_queue=queue,
        task_ignore_result=True,
        task_serializer="json",
        accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=5,
        broker_transport_options=transport,
        task_publish_retry=False,
        worker_cancel_long_running_tasks_on_connection_loss=False,
    )
    return app


def prepare_sqlite_broker(path: Path) -> None:
    """Create the embedded broker file in WAL mode (persistent in the file), so the API's
    publishes and the workers' polling do not lock each other out."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with sqlite3.connect(path, timeout=30) as conn:
        conn.execute("PRAGMA journal_mode=WAL")


@lru_cache(maxsize=8)
def producer(broker_url: str, queue: str) -> Celery:
    """A cached Celery app used only to send messages (one per broker URL and queue)."""
    return make_celery(broker_url, queue)


def send_run_job(settings: Settings, job_id: int) -> None:
    """Publish "run job N"; raises on broker failure (callers keep the job queued)."""
    producer(settings.broker_url, settings.queue).send_task(RUN_JOB, args=[job_id], retry=False)
