"""Sign-in: the answer and the cookie, CSRF, idle and absolute expiry, logout, back-off."""

from __future__ import annotations

import datetime as dt
import hashlib

import pytest
from sqlalchemy import select, update

from backend.db import AuthSessionRow
from tests.conftest import TEST_ADMIN_PASSWORD, TEST_USER_PASSWORD


def login(c, username="admin", password=TEST_ADMIN_PASSWORD):  # noqa: ANN001, ANN201
    return c.post("/api/v1/auth/login", json={"username": username, "password": password})


def test_login_answers_the_token_and_sets_a_strict_httponly_cookie(anon_client, database):
    r = login(anon_client)
    assert r.status_code == 200, r.text
    body = r.json()
    assert set(body) >= {"access_token", "token_type", "expires_at", "csrf_token"}
    assert body["token_type"] == "bearer" and body["user"]["role"] == "admin"
    assert "password_hash" not in r.text
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"exotune_session={body['access_token']};")
    flags = {p.strip().lower() for p in cookie.split(";")}
    assert {"httponly", "samesite=strict", "path=/"} <= flags
    assert "secure" not in flags  # plain http in development
    expires = dt.datetime.fromisoformat(body["expires_at"])
    assert dt.timedelta(minutes=19) < expires - dt.datetime.now(dt.UTC) <= dt.timedelta(minutes=20)
    # only the digest is stored
    with database.session() as s:
        digests = set(s.scalars(select(AuthSessionRow.token_sha256)))
    assert hashlib.sha256(body["access_token"].encode()).hexdigest() in digests
    assert body["access_token"] not in digests


def test_the_cookie_is_secure_when_configured(settings, database):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    with TestClient(create_app(settings.model_copy(update={"cookie_secure": True}), database)) as c:
        r = login(c)
        assert "secure" in {p.strip().lower() for p in r.headers["set-cookie"].split(";")}


def test_wrong_password_unknown_user_and_disabled_user_get_the_same_401(
    anon_client, client, make_user
):
    uid = make_user("clinician", "dora")
    assert client.patch(f"/api/v1/users/{uid}", json={"disabled": True}).status_code == 200
    answers = [
        login(anon_client, "admin", "wrong-password"),
        login(anon_client, "nobody", "wrong-password"),
        login(anon_client, "dora", TEST_USER_PASSWORD),
    ]
    assert [r.status_code for r in answers] == [401, 401, 401]
    assert len({r.json()["errors"][0]["message"] for r in answers}) == 1
    assert "set-cookie" not in answers[0].headers


def test_me_and_logout_with_the_bearer_token(anon_client):
    token = login(anon_client).json()["access_token"]
    anon_client.cookies.clear()
    h = {"Authorization": f"Bearer {token}"}
    me = anon_client.get("/api/v1/auth/me", headers=h).json()
    assert me["kind"] == "user" and me["name"] == "admin" and "users:admin" in me["scopes"]
    assert me["csrf_token"] is None  # bearer calls need none
    assert anon_client.post("/api/v1/auth/logout", headers=h).status_code == 204
    r = anon_client.get("/api/v1/auth/me", headers=h)
    assert r.status_code == 401 and "ended" in r.json()["errors"][0]["message"]


def test_logout_through_the_cookie_ends_the_bearer_token_too(anon_client):
    body = login(anon_client).json()
    h = {"X-CSRF-Token": body["csrf_token"]}
    assert anon_client.post("/api/v1/auth/logout", headers=h).status_code == 204
    assert anon_client.get("/api/v1/patients").status_code == 401  # the cookie was cleared
    r = anon_client.get(
        "/api/v1/patients", headers={"Authorization": f"Bearer {body['access_token']}"}
    )
    assert r.status_code == 401


# --- CSRF ---------------------------------------------------------------------------------


def test_cookie_posts_need_the_csrf_token_bearer_posts_do_not(anon_client):
    body = login(anon_client).json()
    c = anon_client  # carries the cookie now
    r = c.post("/api/v1/patients", json={"code": "CSRF-1"})
    assert r.status_code == 403 and r.json()["errors"][0]["code"] == "csrf_failed"
    r = c.post("/api/v1/patients", json={"code": "CSRF-1"}, headers={"X-CSRF-Token": "forged"})
    assert r.status_code == 403
    r = c.post(
        "/api/v1/patients", json={"code": "CSRF-1"}, headers={"X-CSRF-Token": body["csrf_token"]}
    )
    assert r.status_code == 201, r.text
    assert c.get("/api/v1/patients").status_code == 200  # safe methods need none
    # the dashboard gets the token back after a reload from /auth/me
    assert c.get("/api/v1/auth/me").json()["csrf_token"] == body["csrf_token"]
    # a bearer call needs no CSRF token, even with the cookie present
    r = c.post(
        "/api/v1/patients",
        json={"code": "CSRF-2"},
        headers={"Authorization": f"Bearer {body['access_token']}"},
    )
    assert r.status_code == 201


def test_another_sign_ins_csrf_token_does_not_fit(anon_client, app):
    from fastapi.testclient import TestClient

    with TestClient(app) as other:
        foreign = login(other).json()["csrf_token"]
    login(anon_client)
    r = anon_client.delete("/api/v1/patients/1", headers={"X-CSRF-Token": foreign})
    assert r.status_code == 403


# --- expiry -------------------------------------------------------------------------------


def _age(database, token: str, **fields) -> None:  # noqa: ANN001
    digest = hashlib.sha256(token.encode()).hexdigest()
    with database.session() as s:
        s.execute(
            update(AuthSessionRow).where(AuthSessionRow.token_sha256 == digest).values(**fields)
        )


def test_an_idle_sign_in_expires(anon_client, database):
    token = login(anon_client).json()["access_token"]
    h = {"Authorization": f"Bearer {token}"}
    now = dt.datetime.now(dt.UTC)
    _age(database, token, last_seen_at=now - dt.timedelta(minutes=19))
    assert anon_client.get("/api/v1/auth/me", headers=h).status_code == 200  # and it is touched
    _age(database, token, last_seen_at=now - dt.timedelta(minutes=21))
    r = anon_client.get("/api/v1/auth/me", headers=h)
    assert r.status_code == 401 and "inactivity" in r.json()["errors"][0]["message"]
    with database.session() as s:
        row = s.scalar(select(AuthSessionRow).order_by(AuthSessionRow.id.desc()))
    assert row.ended_at is not None and row.end_reason == "expired"
    _age(database, token, last_seen_at=now)  # ended stays ended
    assert anon_client.get("/api/v1/auth/me", headers=h).status_code == 401


def test_use_keeps_a_sign_in_alive_until_the_absolute_limit(anon_client, database):
    token = login(anon_client).json()["access_token"]
    h = {"Authorization": f"Bearer {token}"}
    now = dt.datetime.now(dt.UTC)
    _age(database, token, last_seen_at=now - dt.timedelta(minutes=5))
    assert anon_client.get("/api/v1/auth/me", headers=h).status_code == 200
    with database.session() as s:
        seen = s.scalar(select(AuthSessionRow.last_seen_at).order_by(AuthSessionRow.id.desc()))
    assert seen.replace(tzinfo=dt.UTC) > now - dt.timedelta(seconds=5)
    _age(database, token, expires_at=now - dt.timedelta(seconds=1))
    assert anon_client.get("/api/v1/auth/me", headers=h).status_code == 401


def test_the_idle_limit_is_the_setting(settings, database):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    short = settings.model_copy(update={"session_idle_minutes": 1})
    with TestClient(create_app(short, database)) as c:
        token = login(c).json()["access_token"]
        h = {"Authorization": f"Bearer {token}"}
        _age(database, token, last_seen_at=dt.datetime.now(dt.UTC) - dt.timedelta(seconds=61))
        assert c.get("/api/v1/auth/me", headers=h).status_code == 401


def test_disabling_a_user_or_changing_its_password_ends_its_sign_ins(client, client_as):
    c = client_as("clinician")
    assert c.get("/api/v1/auth/me").status_code == 200
    assert client.patch(f"/api/v1/users/{c.user_id}", json={"disabled": True}).status_code == 200
    assert c.get("/api/v1/auth/me").status_code == 401
    d = client_as("viewer")
    r = client.patch(f"/api/v1/users/{d.user_id}", json={"password": "a-new-password-2"})
    assert r.status_code == 200
    assert d.get("/api/v1/auth/me").status_code == 401


def test_admins_cannot_lock_themselves_out(client):
    me = client.get("/api/v1/auth/me").json()
    assert client.patch(f"/api/v1/users/{me['id']}", json={"disabled": True}).status_code == 409
    assert client.patch(f"/api/v1/users/{me['id']}", json={"role": "viewer"}).status_code == 409
    # changing one's own password keeps this sign-in
    assert (
        client.patch(
            f"/api/v1/users/{me['id']}", json={"password": "another-password-3"}
        ).status_code
        == 200
    )
    assert client.get("/api/v1/auth/me").status_code == 200


def test_user_management(client, anon_client):
    r = client.post(
        "/api/v1/users", json={"username": "Eve.Clin", "password": "short", "role": "clinician"}
    )
    assert r.status_code == 422 and r.json()["errors"][0]["column"] == "password"
    r = client.post(
        "/api/v1/users",
        json={"username": "Eve.Clin", "password": "long-enough-pw", "role": "clinician"},
    )
    assert r.status_code == 201, r.text
    assert r.json()["username"] == "eve.clin" and "long-enough-pw" not in r.text
    assert "password_hash" not in r.text and "argon2" not in r.text
    r = client.post(
        "/api/v1/users",
        json={"username": "eve.clin", "password": "long-enough-pw", "role": "viewer"},
    )
    assert r.status_code == 409
    users = client.get("/api/v1/users").json()
    assert users["total"] == 2 and "argon2" not in str(users)
    assert login(anon_client, "EVE.CLIN", "long-enough-pw").status_code == 200


# --- back-off ------------------------------------------------------------------------------


def test_failed_logins_are_slowed_down_per_user(anon_client):
    for _ in range(5):
        assert login(anon_client, "admin", "wrong-password").status_code == 401
    r = login(anon_client, "admin", TEST_ADMIN_PASSWORD)  # even the right one must wait
    assert r.status_code == 429, r.text
    assert 1 <= int(r.headers["retry-after"]) <= 2
    assert r.json()["errors"][0]["code"] == "too_many_requests"
    # another user from the same address is not blocked yet (per-address limit is higher)
    assert login(anon_client, "nobody", "wrong-password").status_code == 401


def test_failed_logins_are_slowed_down_per_address(anon_client, monkeypatch):
    from backend.auth import throttle

    monkeypatch.setattr(throttle, "ADDRESS_LIMIT", 3)  # 20 in production: argon2 takes 0.4 s here
    for i in range(throttle.ADDRESS_LIMIT):
        assert login(anon_client, f"user{i}", "wrong-password").status_code == 401
    r = login(anon_client, "admin", TEST_ADMIN_PASSWORD)
    assert r.status_code == 429


@pytest.mark.parametrize("n,wait", [(4, 0), (5, 2), (6, 4), (12, 256), (30, 900)])
def test_back_off_doubles_and_is_capped(n, wait):
    from backend.auth import throttle

    assert throttle._wait(n, throttle.USER_LIMIT) == wait
