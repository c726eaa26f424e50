"""A database that refuses writes: SQLite made read-only (``PRAGMA query_only``) or full
(``PRAGMA max_page_count`` reached gives ``SQLITE_FULL``, the error a full disk gives).
Writes are a 503 naming the cause and store nothing; reads, bearer tokens and API keys
go on (the audit entry is logged instead); health says degraded."""

from __future__ import annotations

import logging

import pytest
from sqlalchemy import event

from tests.conftest import TEST_ADMIN_PASSWORD, table_counts


def upload_new(client, pid: int):  # noqa: ANN001, ANN201
    """A file the patient does not have yet (a duplicate stores nothing anyway)."""
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    eps = simulate_episodes(["horizontal"], [(20, 25), (30, 35)], episodes_per_pair=3)
    return client.post(
        f"/api/v1/patients/{pid}/sessions", files={"file": ("new.csv", to_canonical_csv(eps))}
    )


def refuse_writes(database, pragma: str):  # noqa: ANN001, ANN201
    """Every new connection of ``database`` runs ``pragma``; the pool starts afresh."""

    def on_connect(conn, _record):  # noqa: ANN001, ANN202
        conn.execute(pragma)

    database.engine.dispose()
    event.listen(database.engine, "connect", on_connect)
    return on_connect


def restore(database, on_connect) -> None:  # noqa: ANN001
    event.remove(database.engine, "connect", on_connect)
    database.engine.dispose()


def assert_unwritable(r, why: str) -> None:  # noqa: ANN001
    assert r.status_code == 503, r.text
    [err] = r.json()["errors"]
    assert err["code"] == "database_unwritable"
    assert err["message"].startswith(f"the database cannot be written: {why}")


@pytest.fixture
def reader(key_client):
    """An API key never used yet: its first use would store its last use."""
    return key_client(["patients:read", "sessions:read"])


def test_a_read_only_database_answers_503_to_writes_and_serves_reads(
    client, anon_client, reader, stored, database, caplog
):
    pid = stored["patient"]["id"]
    hook = refuse_writes(database, "PRAGMA query_only=1")
    try:
        before = table_counts(database, access=True)
        caplog.set_level(logging.ERROR)
        # reads: a bearer token and a first-used API key
        r = client.get(f"/api/v1/patients/{pid}")
        assert r.status_code == 200 and r.json()["code"] == "P-TEST"
        assert reader.get(f"/api/v1/sessions/{stored['session']['id']}").status_code == 200
        assert "audit entry NOT written (read-only), logged:" in caplog.text
        assert f"patient={pid}" in caplog.text  # the entry, in the log
        # writes: 503 naming the cause, nothing stored
        assert_unwritable(client.post("/api/v1/patients", json={"code": "NEW"}), "read-only")
        assert_unwritable(upload_new(client, pid), "read-only")
        assert_unwritable(
            anon_client.post(
                "/api/v1/auth/login", json={"username": "admin", "password": TEST_ADMIN_PASSWORD}
            ),
            "read-only",
        )
        h = anon_client.get("/api/v1/health").json()
        assert (h["status"], h["reason"]) == (
            "degraded",
            "the database cannot be written: read-only",
        )
        assert table_counts(database, access=True) == before
    finally:
        restore(database, hook)
    # writable again: the next write (here the audit entry of a read) clears the report
    assert client.get(f"/api/v1/patients/{pid}").status_code == 200
    assert anon_client.get("/api/v1/health").json() == {
        **h,
        "status": "ok",
        "reason": None,
    }


def test_a_full_database_answers_503_to_an_upload_and_keeps_nothing(
    client, anon_client, stored, database
):
    pid = stored["patient"]["id"]
    with database.engine.connect() as conn:
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar()
    hook = refuse_writes(database, f"PRAGMA max_page_count={pages}")
    try:
        before = table_counts(database)
        assert_unwritable(upload_new(client, pid), "disk full")
        assert table_counts(database) == before
        r = client.get(f"/api/v1/patients/{pid}/sessions")
        assert r.status_code == 200 and r.json()["total"] == 1
        h = anon_client.get("/api/v1/health").json()
        assert (h["status"], h["reason"]) == (
            "degraded",
            "the database cannot be written: disk full",
        )
    finally:
        restore(database, hook)
    # room again: the next write succeeds and health is back
    assert upload_new(client, pid).status_code == 201
    assert anon_client.get("/api/v1/health").json()["status"] == "ok"


def test_other_database_errors_stay_500s(client, stored, database):
    from sqlalchemy import text

    with database.engine.begin() as conn:  # not a refused write: a broken schema
        conn.execute(text("DROP TABLE episode_series"))
    r = client.get(f"/api/v1/episodes/{stored['episode']['id']}/samples")
    assert r.status_code == 500
    assert [e["code"] for e in r.json()["errors"]] == ["internal_error"]
