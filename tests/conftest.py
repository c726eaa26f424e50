"""Shared fixtures: a fresh data directory and migrated database per test, the app, services.

Tests that need PostgreSQL or Redis create and drop their own database or keys.
Under CI (``CI`` set) a missing service fails the test instead of skipping it.

Clients: ``client`` is signed in as the ``admin`` account (bearer token);
``anon_client`` sends no credentials; ``client_as(role)`` signs in a new user of
that role; ``key_client(scopes)`` sends a new API key. Sign-ins are made directly
in the database (no argon2 per test): the template database holds ``admin`` with
``TEST_ADMIN_PASSWORD``, hashed once per run.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

SAMPLES = Path(__file__).parent / "backend" / "ingest" / "samples"
PG_ADMIN_URL = os.environ.get(
    "EXOTUNE_TEST_PG", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
)
REDIS_URL = os.environ.get("EXOTUNE_TEST_REDIS", "redis://127.0.0.1:6379")
TEST_ADMIN_PASSWORD = "test-admin-password"
TEST_USER_PASSWORD = "test-user-password"


def missing_service(what: str) -> None:
    """Skip locally, fail under CI: CI must never pass by skipping what it is meant to test."""
    if os.environ.get("CI"):
        pytest.fail(f"{what} is required under CI but is not available")
    pytest.skip(f"{what} not available")


@pytest.fixture
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from backend.settings import Settings, get_settings

    for key in list(os.environ):
        if key.startswith("EXOTUNE_"):
            monkeypatch.delenv(key)
    get_settings.cache_clear()
    return Settings(data_dir=tmp_path / "data", env="test", _env_file=None)


@pytest.fixture
def cli_env(settings, monkeypatch):
    """The CLI's environment: the test's data directory, settings read afresh around the test."""
    monkeypatch.setenv("EXOTUNE_DATA_DIR", str(settings.data_dir))
    monkeypatch.setenv("EXOTUNE_ENV", "test")
    from backend.settings import get_settings

    get_settings.cache_clear()
    yield settings
    get_settings.cache_clear()


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory) -> Path:
    """One SQLite file migrated to head per test run; each test gets a copy."""
    from backend import migrate
    from backend.auth import service
    from backend.db import Database

    path = tmp_path_factory.mktemp("template") / "exotune.db"
    migrate.upgrade(f"sqlite:///{path}")
    db = Database(f"sqlite:///{path}")
    with db.session() as s:
        service.create_user("admin", TEST_ADMIN_PASSWORD, "admin", db=s)
    db.dispose()
    return path


@pytest.fixture
def database(settings, migrated_template):
    import shutil

    from backend.db import Database

    settings.ensure_data_dir()
    assert settings.database_url == f"sqlite:///{settings.data_dir / 'exotune.db'}"
    shutil.copyfile(migrated_template, settings.data_dir / "exotune.db")
    db = Database(settings.database_url)
    yield db
    db.dispose()


@pytest.fixture
def app(settings, database):
    from backend.app import create_app

    return create_app(settings, database)


def session_headers(db, username: str = "admin") -> dict[str, str]:  # noqa: ANN001
    """A bearer header for a new sign-in of ``username``, made directly in ``db``."""
    from backend.auth import service
    from backend.settings import Settings

    with db.session() as s:
        user = service.get_user_by_name(username, db=s)
        assert user is not None, username
        token, _ = service.start_session(user, db=s, settings=Settings(_env_file=None))
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture(scope="session")
def user_password_hash() -> str:
    from backend.auth.passwords import hash_password

    return hash_password(TEST_USER_PASSWORD)


@pytest.fixture
def make_user(database, user_password_hash):
    """``make_user(role, username=None) -> user id``, password ``TEST_USER_PASSWORD``."""
    from backend.db import UserRow

    counter = iter(range(1, 10_000))

    def make(role: str, username: str | None = None) -> int:
        name = username or f"{role}{next(counter)}"
        with database.session() as s:
            u = UserRow(username=name, password_hash=user_password_hash, role=role)
            s.add(u)
            s.flush()
            return u.id

    return make


@pytest.fixture
def client(app, database) -> Iterator:
    """Signed in as ``admin`` (bearer token)."""
    from fastapi.testclient import TestClient

    with TestClient(app, raise_server_exceptions=False) as c:
        c.headers.update(session_headers(database))
        yield c


@pytest.fixture
def anon_client(app) -> Iterator:
    """No credentials at all."""
    from fastapi.testclient import TestClient

    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


@pytest.fixture
def client_as(app, database, make_user) -> Iterator:
    """``client_as(role, username=None)``: a client signed in as a new user of ``role``."""
    import contextlib

    from fastapi.testclient import TestClient

    from backend.db import UserRow

    with contextlib.ExitStack() as stack:

        def make(role: str, username: str | None = None) -> TestClient:
            uid = make_user(role, username)
            c = stack.enter_context(TestClient(app, raise_server_exceptions=False))
            with database.session() as s:
                name = s.get(UserRow, uid).username
            c.headers.update(session_headers(database, name))
            c.user_id = uid  # type: ignore[attr-defined]
            return c

        yield make


@pytest.fixture
def key_client(app, database) -> Iterator:
    """``key_client(scopes)``: a client that sends a new API key with ``scopes`` (X-API-Key)."""
    import contextlib

    from fastapi.testclient import TestClient

    from backend.auth import service

    with contextlib.ExitStack() as stack:

        def make(scopes: list[str]) -> TestClient:
            with database.session() as s:
                secret, key = service.create_key("test tool", scopes, db=s)
                key_id = key.id
            c = stack.enter_context(TestClient(app, raise_server_exceptions=False))
            c.headers.update({"X-API-Key": secret})
            c.key_id = key_id  # type: ignore[attr-defined]
            c.secret = secret  # type: ignore[attr-defined]
            return c

        yield make


@pytest.fixture
def patient(client) -> dict:
    r = client.post("/api/v1/patients", json={"code": "P-TEST", "notes": "fixture"})
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL database on the local server, dropped afterwards."""
    from sqlalchemy import create_engine, text

    name = f"exotune_test_{uuid.uuid4().hex[:10]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:  # noqa: BLE001
        admin.dispose()
        missing_service(f"PostgreSQL at {PG_ADMIN_URL} ({type(exc).__name__})")
    url = PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    try:
        yield url
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


#: Tables that change with every request by design (sign-ins, the audit log), not data.
ACCESS_TABLES = ("app_user", "api_key", "auth_session", "audit_entry")


def table_counts(db, *, access: bool = False) -> dict[str, int]:  # noqa: ANN001
    """Rows per existing table: how tests prove that a failed request stored nothing.

    ``access=False`` leaves out ``ACCESS_TABLES``: every request is audited.
    """
    from sqlalchemy import func, inspect, select

    from backend.db import Base

    with db.engine.connect() as conn:
        present = set(inspect(conn).get_table_names())
        return {
            t.name: conn.scalar(select(func.count()).select_from(t))
            for t in Base.metadata.sorted_tables
            if t.name in present and (access or t.name not in ACCESS_TABLES)
        }
