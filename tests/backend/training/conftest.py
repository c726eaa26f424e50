"""Real job engines for the tests: ``exotune serve`` and ``exotune worker`` subprocesses, no mocks."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[3]
ADMIN_PASSWORD = "jobs-test-admin-password-0123456789"
#: A small network and few steps: seconds per job on two cores, still the real trainer.
TINY = {
    "hidden_width": 16,
    "hidden_layers": 1,
    "batch_size": 64,
    "n_action_samples": 32,
    "max_steps": 60,
    "eval_interval": 20,
    "log_interval": 10,
    "replicates": 2,
    "eval_max_states": 256,
}
#: About 2 ms a step here: a few seconds of training, long enough to be caught mid-run.
FEW_SECONDS = {**TINY, "max_steps": 3000, "min_steps": 3000}
#: Runs until cancelled (minutes at the max_steps cap).
ENDLESS = {**TINY, "max_steps": 40_000, "min_steps": 40_000}


def wait_for(
    predicate: Callable[[], object], timeout: float = 180.0, every: float = 0.2, what: str = ""
) -> object:
    """Poll until ``predicate()`` is truthy (no fixed sleeps); fail naming ``what`` on time-out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what or predicate}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def base_env(data_dir: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("EXOTUNE_")}
    env.update(
        {
            "EXOTUNE_DATA_DIR": str(data_dir),
            "EXOTUNE_ENV": "test",
            "EXOTUNE_JOB_HEARTBEAT_S": "1",
            "EXOTUNE_ADMIN_PASSWORD": ADMIN_PASSWORD,
            "PYTHONUNBUFFERED": "1",
            **extra,
        }
    )
    return env


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is not None:
        return
    try:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(15)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(5)
    except ProcessLookupError:
        pass


@contextmanager
def spawn(args: list[str], env: dict[str, str], log: Path) -> Iterator[subprocess.Popen]:
    """``python -m backend.cli ARGS`` in its own process group, stopped (with its children) at the end."""
    with log.open("wb") as out:
        p = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", *args],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            yield p
        finally:
            _stop(p)


class Served:
    """A running ``exotune serve`` and an API client signed in to it (when sign-in exists)."""

    def __init__(self, proc: subprocess.Popen, base: str, log: Path):
        self.proc, self.base, self.log = proc, base, log
        self.http = httpx.Client(base_url=base + "/api/v1", timeout=60)

    def sign_in(self) -> None:
        r = self.http.post("/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
        if r.status_code == 200:
            self.http.headers["Authorization"] = f"Bearer {r.json()['access_token']}"

    def job(self, job_id: int) -> dict:
        r = self.http.get(f"/jobs/{job_id}")
        assert r.status_code == 200, r.text
        return r.json()

    def wait_status(self, job_id: int, statuses: tuple[str, ...], timeout: float = 180.0) -> dict:
        wait_for(
            lambda: self.job(job_id)["status"] in statuses,
            timeout,
            what=f"job {job_id} to be {'/'.join(statuses)} (log: {self.log})",
        )
        return self.job(job_id)

    def patient(self, code: str) -> int:
        r = self.http.post("/patients", json={"code": code})
        assert r.status_code == 201, r.text
        return r.json()["id"]

    def upload(
        self,
        patient_id: int,
        task: str = "vertical",
        pairs=((20, 25), (30, 35)),
        seconds: float = 6.0,
        seed: int = 0,
    ) -> dict:
        """Simulated episodes at a few pairs, uploaded through the API."""
        from backend.ingest.writers import to_canonical_csv
        from models.simulator import simulate_episodes

        eps = simulate_episodes(
            [task], list(pairs), episodes_per_pair=3, duration_s=seconds, seed=seed
        )
        r = self.http.post(
            f"/patients/{patient_id}/sessions",
            files={"file": (f"{task}-{seed}.csv", to_canonical_csv(eps), "text/csv")},
        )
        assert r.status_code == 201, r.text
        return r.json()

    def train(self, patient_id: int, scope: str, config: dict) -> list[dict]:
        r = self.http.post(
            f"/patients/{patient_id}/models", json={"scope": scope, "config": config}
        )
        assert r.status_code == 202, r.text
        return r.json()["jobs"]


@contextmanager
def serve(tmp_path: Path, **env: str) -> Iterator[Served]:
    data_dir = tmp_path / "data"
    port = free_port()
    log = tmp_path / f"serve-{port}.log"
    with spawn(["serve", "--port", str(port)], base_env(data_dir, **env), log) as proc:
        served = Served(proc, f"http://127.0.0.1:{port}", log)

        def up() -> bool:
            if proc.poll() is not None:
                pytest.fail(f"serve exited with {proc.returncode}: {log.read_text()[-3000:]}")
            try:
                return served.http.get("/health", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 120, what=f"serve to answer (log: {log})")
        served.sign_in()
        try:
            yield served
        finally:
            served.http.close()


@pytest.fixture
def redis_queue() -> Iterator[str]:
    """A queue name of its own on the local Redis; its keys are deleted afterwards."""
    import redis

    from tests.conftest import REDIS_URL, missing_service

    name = f"exotune-test-{uuid.uuid4().hex[:10]}"
    client = redis.Redis.from_url(REDIS_URL + "/0", socket_connect_timeout=2)
    try:
        client.ping()
    except Exception as exc:  # noqa: BLE001
        missing_service(f"Redis at {REDIS_URL} ({type(exc).__name__})")
    yield name
    for key in client.scan_iter(match=f"*{name}*"):
        client.delete(key)
    client.close()
