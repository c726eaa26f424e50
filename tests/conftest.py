"""Shared fixtures: a fresh data directory and migrated database per test, the app, services.

Tests that need PostgreSQL or Redis create and drop their own database or keys.
Under CI (``CI`` set) a missing service fails the test instead of skipping it.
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


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory) -> Path:
    """One SQLite file migrated to head per test run; each test gets a copy."""
    from backend import migrate

    path = tmp_path_factory.mktemp("template") / "exotune.db"
    migrate.upgrade(f"sqlite:///{path}")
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


@pytest.fixture
def client(app) -> Iterator:
    from fastapi.testclient import TestClient

    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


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


def table_counts(db) -> dict[str, int]:  # noqa: ANN001
    """Rows per table: how tests prove that a failed request stored nothing."""
    from sqlalchemy import func, select

    from backend.db import Base

    with db.engine.connect() as conn:
        return {
            t.name: conn.scalar(select(func.count()).select_from(t))
            for t in Base.metadata.sorted_tables
        }
