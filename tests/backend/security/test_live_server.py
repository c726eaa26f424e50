"""Against a real uvicorn server on loopback: sign-in back-off per address, forged proxy headers.

Clients bind their source address (any of 127.0.0.0/8 works on loopback), so the
server sees the peer addresses a real network would give it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from sqlalchemy import select

from backend.auth import web
from backend.db import AuditRow
from tests.conftest import TEST_ADMIN_PASSWORD, session_headers


@contextlib.contextmanager
def live_server(settings, database) -> Iterator[str]:  # noqa: ANN001
    """The app on 127.0.0.1 with the proxy options ``exotune serve`` gives uvicorn."""
    import uvicorn

    from backend.app import create_app

    config = uvicorn.Config(
        create_app(settings, database),
        host="127.0.0.1",
        port=0,
        log_level="warning",
        access_log=False,
        **web.proxy_options(settings),
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        for _ in range(600):
            if server.started or not thread.is_alive():
                break
            time.sleep(0.05)
        assert server.started, "uvicorn did not start"
        port = server.servers[0].sockets[0].getsockname()[1]
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=30)


def client_from(address: str, base: str) -> httpx.Client:
    """An HTTP client whose connections leave from ``address``."""
    return httpx.Client(
        base_url=base, transport=httpx.HTTPTransport(local_address=address), timeout=60
    )


def login(c: httpx.Client, password: str) -> httpx.Response:
    return c.post("/api/v1/auth/login", json={"username": "admin", "password": password})


def test_wrong_passwords_from_one_address_do_not_lock_out_the_user_elsewhere(
    settings, database, monkeypatch
):
    from backend.auth import throttle

    # a long first wait, so that a slow machine cannot let the attacker through by accident
    monkeypatch.setattr(throttle, "FIRST_WAIT", 120.0)
    with (
        live_server(settings, database) as base,
        client_from("127.0.0.3", base) as attacker,
        client_from("127.0.0.2", base) as user,
    ):
        for _ in range(throttle.USER_LIMIT):
            assert login(attacker, "wrong-password").status_code == 401
        r = login(attacker, TEST_ADMIN_PASSWORD)
        assert r.status_code == 429
        wait = int(r.headers["retry-after"])
        r = login(user, TEST_ADMIN_PASSWORD)  # a clean address: the right password works
        assert r.status_code == 200, r.text
        r = login(attacker, TEST_ADMIN_PASSWORD)  # the user's success does not free the attacker
        assert r.status_code == 429
        assert login(attacker, "wrong-password").status_code == 429
    assert wait > 60
    with database.session() as s:
        rows = s.scalars(select(AuditRow).where(AuditRow.action == "login")).all()
        seen = {(e.client, e.outcome) for e in rows}
    assert seen == {("127.0.0.3", "failure"), ("127.0.0.3", "throttled"), ("127.0.0.2", "success")}


def _clients_recorded(database) -> list[str]:  # noqa: ANN001
    with database.session() as s:
        return list(
            s.scalars(
                select(AuditRow.client)
                .where(AuditRow.action == "list_patients")
                .order_by(AuditRow.id)
            )
        )


FORGED = {"X-Forwarded-For": "203.0.113.7"}


def test_forwarded_for_is_ignored_unless_a_proxy_is_named(settings, database):
    headers = {**session_headers(database), **FORGED}
    with live_server(settings, database) as base:
        for address in ("127.0.0.1", "127.0.0.3"):
            with client_from(address, base) as c:
                assert c.get("/api/v1/patients", headers=headers).status_code == 200
    assert _clients_recorded(database) == ["127.0.0.1", "127.0.0.3"]


def test_forwarded_for_is_used_only_from_the_named_proxy(settings, database):
    proxied = settings.model_copy(update={"forwarded_allow_ips": "127.0.0.2"})
    headers = {**session_headers(database), **FORGED}
    with live_server(proxied, database) as base:
        for address in ("127.0.0.2", "127.0.0.1", "127.0.0.3"):
            with client_from(address, base) as c:
                assert c.get("/api/v1/patients", headers=headers).status_code == 200
    assert _clients_recorded(database) == ["203.0.113.7", "127.0.0.1", "127.0.0.3"]


def test_proxy_options_follow_the_setting(settings):
    assert web.proxy_options(settings) == {"proxy_headers": False}
    s = settings.model_copy(update={"forwarded_allow_ips": "10.0.0.5,10.1.0.0/16"})
    assert web.proxy_options(s) == {
        "proxy_headers": True,
        "forwarded_allow_ips": "10.0.0.5,10.1.0.0/16",
    }


@pytest.mark.parametrize("value", ["not-an-address", "10.0.0.300", "10.0.0.0/99"])
def test_a_bad_proxy_address_is_refused_naming_the_setting(tmp_path, value):
    from pydantic import ValidationError

    from backend.settings import Settings

    with pytest.raises(ValidationError, match="EXOTUNE_FORWARDED_ALLOW_IPS"):
        Settings(data_dir=tmp_path, forwarded_allow_ips=value, _env_file=None)


def counted_checks(monkeypatch) -> list[int]:  # noqa: ANN001
    """Counts the real argon2 checks of sign-ins (the real function still runs)."""
    from backend.auth import passwords

    calls: list[int] = []
    real = passwords.verify_password

    def counting(stored, password):  # noqa: ANN001, ANN202
        calls.append(1)
        return real(stored, password)

    monkeypatch.setattr(passwords, "verify_password", counting)
    return calls


def parallel_logins(base: str, names: list[str]) -> list[int]:
    """One wrong-password sign-in per name, all at once, from 127.0.0.4; their statuses."""
    from concurrent.futures import ThreadPoolExecutor

    start = threading.Barrier(len(names))

    def one(name: str) -> int:
        with client_from("127.0.0.4", base) as c:
            start.wait()
            r = c.post("/api/v1/auth/login", json={"username": name, "password": "wrong-password"})
            return r.status_code

    with ThreadPoolExecutor(len(names)) as pool:
        return list(pool.map(one, names))


@pytest.mark.parametrize("n", [30, 60])
def test_parallel_wrong_passwords_run_at_most_the_allowed_checks(
    settings, database, monkeypatch, n
):
    from backend.auth import throttle

    monkeypatch.setattr(throttle, "FIRST_WAIT", 120.0)  # no wait can end during the burst
    checks = counted_checks(monkeypatch)
    with live_server(settings, database) as base:
        statuses = parallel_logins(base, ["admin"] * n)
    assert len(checks) == throttle.USER_LIMIT, len(checks)
    assert sorted(statuses) == [401] * throttle.USER_LIMIT + [429] * (n - throttle.USER_LIMIT)
    with database.session() as s:
        outcomes = list(s.scalars(select(AuditRow.outcome).where(AuditRow.action == "login")))
    assert sorted(outcomes) == sorted(
        ["failure"] * throttle.USER_LIMIT + ["throttled"] * (n - throttle.USER_LIMIT)
    )


def test_parallel_wrong_passwords_for_many_names_stop_at_the_address_limit(
    settings, database, monkeypatch
):
    from backend.auth import throttle

    monkeypatch.setattr(throttle, "FIRST_WAIT", 120.0)
    checks = counted_checks(monkeypatch)
    with live_server(settings, database) as base:
        statuses = parallel_logins(base, [f"user{i}" for i in range(throttle.ADDRESS_LIMIT + 8)])
    assert len(checks) == throttle.ADDRESS_LIMIT, len(checks)
    assert statuses.count(401) == throttle.ADDRESS_LIMIT and statuses.count(429) == 8
