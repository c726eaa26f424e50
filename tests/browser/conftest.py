"""Browser tests: Debian's Chromium driven by Playwright against a real ``exotune serve``.

The server runs in a subprocess on a free loopback port with a fresh data directory and
the demo patient; the admin password is set through ``EXOTUNE_ADMIN_PASSWORD``. Every
test's page records responses and console messages: a 5xx response, an uncaught page
error, an unexpected 4xx, or a console error other than the browser's own line for an
expected 4xx fails the test. Screenshots go to ``test-artifacts/screenshots/``.

Locally a missing Chromium or Playwright skips these tests; under CI (``CI`` set) it fails
them. Never ``playwright install``: the browser is ``apt-get install chromium``.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts" / "screenshots"
DOCS_SHOTS = ROOT / "docs" / "screenshots"
CHROMIUM = os.environ.get("EXOTUNE_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-gpu",
]
ROUND_GAP_S = 3.0  # EXOTUNE_ROUND_GAP_S of the test server (backend.rounds)
BROWSER_4XX_LINE = re.compile(
    r"Failed to load resource: the server responded with a status of (4\d\d)"
)


def _missing(what: str) -> None:
    """Skip locally, fail under CI: CI must never pass by skipping what it is meant to test."""
    if os.environ.get("CI"):
        pytest.fail(f"{what} is required under CI but is not available")
    pytest.skip(f"{what} not available")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    base: str
    data_dir: Path
    admin_password: str
    log: Path


@pytest.fixture(scope="session")
def server(tmp_path_factory) -> Iterator[Server]:
    """``exotune serve --demo`` on a fresh data directory (the demo patient is DEMO-001, id 1)."""
    tmp = tmp_path_factory.mktemp("browser-server")
    data_dir = tmp / "data"
    password = "Test-" + secrets.token_urlsafe(16)
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("EXOTUNE_")}
    env.update(
        {
            "EXOTUNE_DATA_DIR": str(data_dir),
            "EXOTUNE_ADMIN_PASSWORD": password,
            "EXOTUNE_ENV": "development",
            # a fitting's rounds: uploads this far apart (the tests wait as long between
            # rounds, for the recording the simulator stands in for)
            "EXOTUNE_ROUND_GAP_S": str(ROUND_GAP_S),
        }
    )
    log = tmp / "server.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "serve", "--port", str(port), "--demo"],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: the embedded worker goes with it
        )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 240
        while True:
            if proc.poll() is not None:
                pytest.fail(f"the server exited ({proc.returncode}):\n{log.read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(f"{base}/api/v1/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"the server did not start:\n{log.read_text()[-3000:]}")
            time.sleep(0.3)
        yield Server(base, data_dir, password, log)
    finally:
        _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """Stop the server and everything it started (its worker), by process group."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(15)
    time.sleep(1)  # the worker's own shutdown
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="session")
def browser() -> Iterator:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("Playwright for Python (pip install playwright)")
    if not Path(CHROMIUM).exists():
        _missing(f"Chromium at {CHROMIUM} (apt-get install chromium)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@dataclass
class Watched:
    """A page and what it saw: responses, console errors, page errors."""

    page: object
    name: str
    responses: list[tuple[int, str, str]] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    expected_4xx: list[tuple[int, str]] = field(default_factory=list)
    expected_console: list[str] = field(default_factory=list)
    shots: list[Path] = field(default_factory=list)

    def expect(self, status: int, path_part: str) -> None:
        """Declare a 4xx answer this test provokes on purpose (status, part of the URL path)."""
        self.expected_4xx.append((status, path_part))

    def expect_console_error(self, part: str) -> None:
        """Declare a console error this test provokes on purpose (part of its text)."""
        self.expected_console.append(part)

    def shot(self, step: str, *, docs: str | None = None, full_page: bool = True) -> Path:
        """Screenshot into test-artifacts/screenshots/; ``docs``: also copy to docs/screenshots/."""
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{self.name}-{step}.png"
        # From the top (the bar is sticky), without the transient messages in the corner.
        self.page.evaluate(
            "() => { window.scrollTo(0, 0); document.getElementById('toasts')?.style.setProperty('visibility', 'hidden'); }"
        )
        self.page.screenshot(path=str(path), full_page=full_page)
        self.page.evaluate(
            "() => document.getElementById('toasts')?.style.removeProperty('visibility')"
        )
        self.shots.append(path)
        if docs:
            DOCS_SHOTS.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, DOCS_SHOTS / f"{docs}.png")
        return path

    def problems(self) -> list[str]:
        out = []
        seen_4xx = []
        for status, method, url in self.responses:
            if status >= 500:
                out.append(f"{status} from {method} {url}")
            elif status >= 400:
                seen_4xx.append(status)
                if not any(s == status and part in url for s, part in self.expected_4xx):
                    out.append(f"unexpected {status} from {method} {url}")
        budget = list(seen_4xx)
        for text in self.console_errors:
            m = BROWSER_4XX_LINE.search(text)
            if m and int(m.group(1)) in budget:
                budget.remove(int(m.group(1)))  # the browser's own line for a 4xx we accepted
            elif any(part in text for part in self.expected_console):
                continue
            else:
                out.append(f"console error: {text}")
        out += [f"page error: {e}" for e in self.page_errors]
        return out


def _watch(context, name: str) -> Watched:
    page = context.new_page()
    w = Watched(page, name)
    page.on("response", lambda r: w.responses.append((r.status, r.request.method, r.url)))
    page.on("console", lambda m: m.type == "error" and w.console_errors.append(m.text))
    page.on("pageerror", lambda e: w.page_errors.append(str(e)))
    page.on(
        "dialog", lambda d: (w.page_errors.append(f"unexpected dialog: {d.message}"), d.dismiss())
    )
    page.set_default_timeout(20_000)
    return w


def _make_page(browser, request, viewport) -> Iterator[Watched]:
    context = browser.new_context(viewport=viewport, locale="en-GB", timezone_id="Europe/London")
    w = _watch(context, request.node.name.replace("[", "-").replace("]", ""))
    try:
        yield w
    finally:
        try:
            if request.node.rep_call.failed if hasattr(request.node, "rep_call") else False:
                w.shot("at-failure")
        except Exception:  # noqa: BLE001 - a screenshot must not hide the failure
            pass
        context.close()
    problems = w.problems()
    assert not problems, "the page saw problems:\n" + "\n".join(problems)


@pytest.fixture
def page(browser, request) -> Iterator[Watched]:
    """A fresh browser context at 1280x800."""
    yield from _make_page(browser, request, {"width": 1280, "height": 800})


@pytest.fixture
def tablet(browser, request) -> Iterator[Watched]:
    """A fresh browser context at tablet size, 768x1024."""
    yield from _make_page(browser, request, {"width": 768, "height": 1024})


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):  # noqa: ANN001, ANN201
    outcome = yield
    rep = outcome.get_result()
    if rep.when == "call":
        item.rep_call = rep


def sign_in(w: Watched, server: Server, *, then: str | None = None) -> None:
    """Open the dashboard (at ``then``, a hash route) and sign in as admin through the form."""
    page = w.page
    w.expect(401, "/api/v1/auth/me")  # the first look: not signed in yet
    page.goto(server.base + "/" + (then or ""))
    page.wait_for_selector("form.signin input[name=username]")
    page.fill("input[name=username]", "admin")
    page.fill("input[name=password]", server.admin_password)
    page.click("form.signin button[type=submit]")
    page.wait_for_selector("[data-testid=signed-in-user]")


def new_patient_with_file(
    w: Watched, server: Server, code: str, name: str, data: bytes, task: str
) -> int:
    """Signed in, from the patient list: create patient ``code`` and upload ``data`` as the
    file ``name`` of ``task``; the patient's id."""
    page = w.page
    page.goto(server.base + "/#/patients")
    page.wait_for_selector("[data-testid=patients-table]")
    page.fill("input[name=code]", code)
    page.click("text=Create patient")
    page.wait_for_selector("[data-testid=patient-code]")
    pid = int(page.url.rsplit("/", 1)[1])
    page.set_input_files(
        "input[type=file]", files=[{"name": name, "mimeType": "text/csv", "buffer": data}]
    )
    page.fill("input[name=task]", task)
    page.click("form.upload button[type=submit]")
    page.wait_for_selector(f'.upload-item.is-ok[data-file="{name}"]', timeout=120_000)
    return pid


def start_training(page, scope: str, *, max_steps: int, replicates: int = 2) -> str:
    """On a patient's training page: train ``scope`` with these settings; the job's id."""
    page.click("text=Training settings")
    page.fill("input[name=max_steps]", str(max_steps))
    page.fill("input[name=replicates]", str(replicates))
    page.check(f"input[name=scope][value={scope}]")
    page.click("text=Start training")
    return page.wait_for_selector("[data-testid=job]").get_attribute("data-job")
