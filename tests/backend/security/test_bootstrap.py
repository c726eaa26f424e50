"""The first admin account, and production refusing placeholder secrets."""

from __future__ import annotations

import os
import stat

import pytest
from pydantic import ValidationError

from backend.auth import bootstrap
from backend.settings import Settings


@pytest.fixture
def empty_db(settings):
    from backend import migrate
    from backend.db import Database

    settings.ensure_data_dir()
    migrate.upgrade(settings.database_url)
    db = Database(settings.database_url)
    yield db
    db.dispose()


def test_first_start_generates_a_password_shown_once_and_kept_private(settings, empty_db, capsys):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    app = create_app(settings, empty_db)
    err = capsys.readouterr().err
    path = settings.data_dir / bootstrap.PASSWORD_FILE
    password = path.read_text().strip()
    assert f"password: {password}" in err and "user:     admin" in err
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    with TestClient(app) as c:
        r = c.post("/api/v1/auth/login", json={"username": "admin", "password": password})
        assert r.status_code == 200
    create_app(settings, empty_db)  # a second start creates and prints nothing
    assert "password" not in capsys.readouterr().err


def test_the_admin_password_setting_is_used_and_not_written(settings, empty_db, capsys):
    from backend.auth import passwords, service

    s = settings.model_copy(update={"admin_password": "from-the-environment"})
    assert bootstrap.ensure_admin(empty_db, s) is None
    assert not (settings.data_dir / bootstrap.PASSWORD_FILE).exists()
    assert "from-the-environment" not in capsys.readouterr().err
    with empty_db.session() as db:
        admin = service.get_user_by_name("admin", db=db)
        assert admin.role == "admin"
        assert passwords.verify_password(admin.password_hash, "from-the-environment")
        assert admin.password_hash.startswith("$argon2id$")


def test_an_account_named_admin_made_first_is_left_as_it_is(settings, empty_db):
    """The race ``ensure_admin`` allows for (another process created ``admin`` between its
    count and its insert) answers as the name being taken does: nothing is created."""
    from backend.auth import service

    with empty_db.session() as db:
        service.create_user("admin", "a-clinicians-password", "clinician", db=db)
    s = settings.model_copy(update={"admin_password": "from-the-environment"})
    assert bootstrap.ensure_admin(empty_db, s) is None
    with empty_db.session() as db:
        assert service.get_user_by_name("admin", db=db).role == "clinician"


PROD = {
    "env": "production",
    "secret_key": "k" * 40,
    "cookie_secure": True,
    "_env_file": None,
}


def test_production_accepts_real_secrets(tmp_path):
    Settings(data_dir=tmp_path, **PROD)
    Settings(data_dir=tmp_path, admin_password="a-real-long-password", **PROD)


@pytest.mark.parametrize(
    "override",
    [
        {"secret_key": "changeme"},
        {"secret_key": "short"},
        {"cookie_secure": False},
        {"admin_password": "admin"},
        {"admin_password": "password"},
        {"admin_password": "changeme"},
        {"admin_password": "short"},
    ],
)
def test_production_refuses_placeholders_and_insecure_cookies(tmp_path, override):
    with pytest.raises(ValidationError):
        Settings(data_dir=tmp_path, **{**PROD, **override})
