"""What ``exotune serve`` leaves on screen the first time: the address and the admin's
password are its last lines; the embedded worker's banner goes to its log file."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from tests.backend.training.conftest import base_env, free_port, spawn, wait_for

pytestmark = pytest.mark.slow


def test_first_start_ends_with_the_address_and_the_password(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    port = free_port()
    log = tmp_path / "serve.log"
    env = base_env(data_dir)
    del env["EXOTUNE_ADMIN_PASSWORD"]  # a first start on a machine nobody configured
    with spawn(["serve", "--port", str(port)], env, log) as proc:

        def up() -> bool:
            assert proc.poll() is None, log.read_text()[-3000:]
            try:
                return httpx.get(f"http://127.0.0.1:{port}/api/v1/health").status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 120, what="serve to answer")
        worker_log = data_dir / "worker.log"
        wait_for(
            lambda: worker_log.exists() and "ready" in worker_log.read_text(),
            60,
            what="the worker's banner in its log",
        )
        password = (data_dir / "admin_password").read_text().strip()
        r = httpx.post(
            f"http://127.0.0.1:{port}/api/v1/auth/login",
            json={"username": "admin", "password": password},
        )
        assert r.status_code == 200, r.text
    lines = [ln for ln in log.read_text().splitlines() if ln.strip()]
    # the start-up output ends before the first request's log line
    startup = [ln for ln in lines if "GET /api/v1/health" not in ln and "POST " not in ln]
    startup = [ln for ln in startup if not ln.startswith("INFO:") and "shutdown" not in ln.lower()]
    assert startup[-2].strip() == f"Open   http://127.0.0.1:{port}/"
    assert startup[-1].strip() == f"Sign in as admin with the password {password}"
    text = log.read_text()
    assert "celery" not in text.lower() and "-------------- " not in text  # the banner is not here
    assert "[queues]" in worker_log.read_text()
