"""Weak passwords: too short or on the list of common passwords, for every way a password is set."""

from __future__ import annotations

import io

import pytest

from backend.auth import bootstrap, passwords

WEAK = ["password12", "qwertyuiop", "1234567890", "Password123", "iloveyou12"]


@pytest.mark.parametrize("pw", WEAK)
def test_common_passwords_are_refused(pw):
    why = passwords.check_policy(pw)
    assert why is not None and "common" in why


def test_short_passwords_are_refused_and_good_ones_pass():
    assert "at least" in passwords.check_policy("a7#kQ2")
    assert passwords.check_policy("correct horse battery staple") is None
    assert passwords.check_policy("t3a-kettle-on-mars") is None


@pytest.mark.parametrize("pw", ["password12", "short"])
def test_the_api_refuses_weak_passwords_on_create_and_reset(client, make_user, pw):
    r = client.post("/api/v1/users", json={"username": "wendy", "password": pw, "role": "viewer"})
    assert r.status_code == 422 and r.json()["errors"][0]["code"] == "weak_password"
    uid = make_user("viewer", "walt")
    r = client.patch(f"/api/v1/users/{uid}", json={"password": pw})
    assert r.status_code == 422 and r.json()["errors"][0]["code"] == "weak_password"


def test_the_cli_refuses_a_weak_password(settings, monkeypatch, capsys):
    from backend.cli import main
    from backend.settings import get_settings

    monkeypatch.setenv("EXOTUNE_DATA_DIR", str(settings.data_dir))
    get_settings.cache_clear()
    monkeypatch.setattr("sys.stdin", io.StringIO("password12\n"))
    rc = main(["users", "create", "weak", "--password-stdin"])
    assert rc == 1 and "common" in capsys.readouterr().err
    get_settings.cache_clear()


def test_a_weak_bootstrap_password_is_refused(settings):
    from backend import migrate
    from backend.db import Database

    settings.ensure_data_dir()
    migrate.upgrade(settings.database_url)
    db = Database(settings.database_url)
    try:
        weak = settings.model_copy(update={"admin_password": "password12"})
        with pytest.raises(bootstrap.BootstrapError, match="EXOTUNE_ADMIN_PASSWORD.*common"):
            bootstrap.ensure_admin(db, weak)
        from sqlalchemy import func, select

        from backend.db import UserRow

        with db.session() as s:
            assert s.scalar(select(func.count()).select_from(UserRow)) == 0
    finally:
        db.dispose()


# --- surrounding whitespace: refused outright, at every entry point -------------------------

PADDED = [
    "password12 ",
    " password12",
    "\tpassword12",
    "t3a-kettle-on-mars\n",
    "t3a-kettle-on-mars ",
]


@pytest.mark.parametrize("pw", PADDED)
def test_surrounding_whitespace_is_refused_saying_so(pw):
    why = passwords.check_policy(pw)
    assert why is not None and "begin or end" in why
    assert passwords.check_policy(pw.strip()) != why  # the same password as typed, stripped


def test_inner_spaces_are_fine():
    assert passwords.check_policy("correct horse battery staple") is None


@pytest.mark.parametrize("pw", PADDED)
def test_the_api_refuses_surrounding_whitespace_on_create_and_reset(client, make_user, pw):
    r = client.post("/api/v1/users", json={"username": "wendy", "password": pw, "role": "viewer"})
    assert r.status_code == 422, r.text
    err = r.json()["errors"][0]
    assert (err["code"], err["column"]) == ("weak_password", "password")
    assert "begin or end" in err["message"]
    uid = make_user("viewer", "walt")
    r = client.patch(f"/api/v1/users/{uid}", json={"password": pw})
    assert r.status_code == 422 and "begin or end" in r.json()["errors"][0]["message"]


@pytest.mark.parametrize("pw", ["password12 ", " password12", "\tpassword12"])
def test_a_padded_bootstrap_password_is_refused(settings, monkeypatch, pw):
    from sqlalchemy import func, select

    from backend import migrate
    from backend.db import Database, UserRow
    from backend.settings import Settings

    settings.ensure_data_dir()
    migrate.upgrade(settings.database_url)
    monkeypatch.setenv("EXOTUNE_ADMIN_PASSWORD", pw)  # read from the environment, as served
    configured = Settings(data_dir=settings.data_dir, env="test", _env_file=None)
    assert configured.admin_password == pw
    db = Database(settings.database_url)
    try:
        with pytest.raises(bootstrap.BootstrapError, match="EXOTUNE_ADMIN_PASSWORD.*begin or end"):
            bootstrap.ensure_admin(db, configured)
        with db.session() as s:
            assert s.scalar(select(func.count()).select_from(UserRow)) == 0
    finally:
        db.dispose()
