"""``exotune worker``: a Celery worker that runs training jobs, with a reaper beside it.

``serve`` starts ``WORKERS`` of these as subprocesses and restarts any that
dies (``WorkerSupervisor``); on other machines run ``exotune worker`` with the
same ``EXOTUNE_DATABASE_URL`` and ``EXOTUNE_BROKER_URL``.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time
from functools import lru_cache
from pathlib import Path

from backend.db import Database
from backend.settings import Settings, get_settings
from backend.training.engine import RUN_JOB, make_celery
from backend.training.reaper import Reaper
from backend.training.runner import run_next

log = logging.getLogger("exotune.jobs")


@lru_cache(maxsize=1)
def _process_db(url: str, pid: int) -> Database:
    """One engine per process (a forked pool child must not share its parent's connections)."""
    del pid
    return Database(url)


def build_worker_app(settings: Settings):  # noqa: ANN201
    app = make_celery(settings.broker_url, settings.queue)

    @app.task(name=RUN_JOB, acks_late=True, ignore_result=True)
    def run(job_id: int) -> str:
        # "run job N" wakes the worker; it runs the fairest queued job (runner.run_next)
        return run_next(_process_db(settings.database_url, os.getpid()), settings, int(job_id))

    return app


def run_worker(
    settings: Settings | None = None, concurrency: int = 1, loglevel: str = "INFO"
) -> None:
    """Run a worker in this process until it is stopped."""
    settings = settings or get_settings()
    settings.ensure_data_dir()
    app = build_worker_app(settings)
    reaper = Reaper(Database(settings.database_url), settings)
    reaper.start()
    pool = "solo" if concurrency == 1 else "prefork"
    argv = [
        "worker",
        f"--loglevel={loglevel}",
        f"--concurrency={concurrency}",
        f"--pool={pool}",
        "--hostname",
        f"exotune-{os.getpid()}@%h",
        "--queues",
        settings.queue,
        "--without-gossip",
        "--without-mingle",
    ]
    try:
        app.worker_main(argv)
    finally:
        reaper.stop()


def _die_with_parent() -> None:
    """In the child, before exec: the kernel kills it when ``serve`` goes, however it goes.

    uvicorn re-raises SIGTERM after its shutdown, so ``serve`` can end before any
    ``finally`` runs; without this its embedded workers would live on as orphans.
    A job they were running is re-queued by the reaper. Linux only; a no-op elsewhere.
    """
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)


class WorkerSupervisor(threading.Thread):
    """Keeps ``count`` ``exotune worker`` subprocesses alive: a worker that dies is restarted."""

    def __init__(
        self,
        count: int,
        env: dict[str, str] | None = None,
        poll_s: float = 1.0,
        log_path: Path | None = None,
    ):
        super().__init__(daemon=True, name="exotune-worker-supervisor")
        self.count, self.env, self.poll_s = count, env, poll_s
        self.log_path = log_path  # the workers' output (Celery's banner, their logs); None: ours
        self.procs: list[subprocess.Popen] = []
        self.restarts = 0
        self.stopped = threading.Event()

    def _spawn(self) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "backend.cli", "worker", "--embedded"]
        out = None
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            out = self.log_path.open("ab")  # the child keeps its own copy of the descriptor
        try:
            return subprocess.Popen(
                cmd,
                env={**os.environ, **(self.env or {})},
                preexec_fn=_die_with_parent,
                stdout=out,
                stderr=subprocess.STDOUT if out is not None else None,
            )
        finally:
            if out is not None:
                out.close()

    def start(self) -> None:
        """Start the workers now (so that what ``serve`` prints next comes after this
        line), then watch them in the thread."""
        self.procs = [self._spawn() for _ in range(self.count)]
        where = f"; their output in {self.log_path}" if self.log_path is not None else ""
        log.info(
            "started %d embedded worker(s): pids %s%s",
            self.count,
            [p.pid for p in self.procs],
            where,
        )
        super().start()

    def run(self) -> None:
        while not self.stopped.wait(self.poll_s):
            for i, p in enumerate(self.procs):
                if p.poll() is not None and not self.stopped.is_set():
                    log.warning(
                        "embedded worker pid %s exited with %s: restarting it", p.pid, p.returncode
                    )
                    self.procs[i] = self._spawn()
                    self.restarts += 1

    def stop(self, timeout: float = 10.0) -> None:
        self.stopped.set()
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        deadline = time.monotonic() + timeout
        for p in self.procs:
            try:
                p.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
