"""Helpers shared by the benchmarks: a real server on a free loopback port, machine facts."""

from __future__ import annotations

import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
ADMIN_PASSWORD = "bench-admin-password-0123456789"


def api_key(base: str) -> str:
    """Sign in as the bootstrap admin and issue an API key with every clinic scope."""
    from backend.auth.scopes import KEY_SCOPES

    # a sign-in hashes the password (argon2id): seconds on a loaded machine, past httpx's 5 s
    login = httpx.post(
        f"{base}/api/v1/auth/login",
        json={"username": "admin", "password": ADMIN_PASSWORD},
        timeout=60,
    )
    login.raise_for_status()
    r = httpx.post(
        f"{base}/api/v1/api-keys",
        json={"name": "bench", "scopes": list(KEY_SCOPES)},
        headers={"Authorization": f"Bearer {login.json()['access_token']}"},
        timeout=60,
    )
    r.raise_for_status()
    return r.json()["key"]


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB, Python {platform.python_version()}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mib(pid: int) -> float:
    """Current resident memory of a process."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


@contextmanager
def server(
    env: dict[str, str] | None = None,
    data_dir: Path | None = None,
    demo: bool = False,
    module: str = "backend.cli",
    root: Path = ROOT,
):
    """``exotune serve`` in a subprocess on a fresh data directory; yields (base_url, Popen).

    ``module``: what ``python -m`` runs with ``serve`` (a benchmark's instrumented copy);
    ``root``: the source tree it runs from (another checkout, for a before/after run)."""
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        full_env = {
            **os.environ,
            "EXOTUNE_DATA_DIR": str(data_dir or Path(tmp) / "data"),
            "EXOTUNE_MAX_UPLOAD_MB": "500",
            "EXOTUNE_ADMIN_PASSWORD": ADMIN_PASSWORD,
            "EXOTUNE_WORKERS": "0",
            **(env or {}),
        }
        cmd = [sys.executable, "-m", module, "serve", "--port", str(port)] + (
            ["--demo"] if demo else []
        )
        # the server's log goes to a file: a pipe nobody reads blocks a chatty server once full
        log = open(Path(tmp) / "server.log", "w+b")  # noqa: SIM115 (closed in finally)
        proc = subprocess.Popen(cmd, cwd=root, env=full_env, stdout=subprocess.DEVNULL, stderr=log)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                if proc.poll() is not None:
                    log.seek(0)
                    raise RuntimeError(f"server exited: {log.read().decode()[-2000:]}")
                try:
                    if httpx.get(f"{base}/api/v1/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            else:
                raise RuntimeError("server did not start")
            yield base, proc
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
            log.close()
