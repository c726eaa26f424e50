"""Ids are never reused: deleting the newest row does not hand its id to the next one.

Checked through the API on SQLite, after migration 0004 on populated SQLite and
PostgreSQL (ids already named in the audit log count as used), and across
``exotune db copy``, which carries the high-water marks into PostgreSQL.
"""

from __future__ import annotations

import pytest
from alembic.script import ScriptDirectory
from sqlalchemy import text

from backend import migrate
from backend.db import Database
from tests.conftest import SAMPLES


def _new_patient(db: Database, code: str) -> int:
    from backend import patients

    with db.session() as s:
        return patients.create_patient(code, db=s).id


def _delete(db: Database, table: str, ident: int) -> None:
    with db.engine.begin() as c:
        c.execute(text(f"DELETE FROM {table} WHERE id = :id"), {"id": ident})


def test_the_api_never_reuses_an_id(client, database):
    ids = [client.post("/api/v1/patients", json={"code": f"R-{i}"}).json()["id"] for i in range(3)]
    assert client.delete(f"/api/v1/patients/{ids[-1]}").status_code == 204
    again = client.post("/api/v1/patients", json={"code": "R-new"}).json()["id"]
    assert again > ids[-1]

    pid = ids[0]
    up = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": ("c.csv", (SAMPLES / "canonical-example.csv").read_bytes())},
        data={"task": "vertical"},
    ).json()
    assert client.delete(f"/api/v1/sessions/{up['id']}").status_code == 204
    up2 = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": ("c.csv", (SAMPLES / "canonical-example.csv").read_bytes())},
        data={"task": "vertical"},
    ).json()
    assert up2["id"] > up["id"]
    assert min(e["id"] for e in up2["episodes"]) > max(e["id"] for e in up["episodes"])

    body = {"username": "gone", "password": "a-fine-long-passphrase", "role": "viewer"}
    uid = client.post("/api/v1/users", json=body).json()["id"]
    _delete(database, "app_user", uid)
    uid2 = client.post("/api/v1/users", json={**body, "username": "next"}).json()["id"]
    assert uid2 > uid

    kid = client.post("/api/v1/api-keys", json={"name": "k", "scopes": ["patients:read"]}).json()[
        "id"
    ]
    _delete(database, "api_key", kid)
    kid2 = client.post("/api/v1/api-keys", json={"name": "k2", "scopes": ["patients:read"]}).json()
    assert kid2["id"] > kid


def _populate_at_0003(db: Database) -> None:
    """Three patients, then the newest deleted; the audit names a patient 7 deleted earlier."""
    with db.engine.begin() as c:
        for i in (1, 2, 3):
            c.execute(
                text(
                    "INSERT INTO patient (id, code, created_at, updated_at) "
                    "VALUES (:i, :code, CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"
                ),
                {"i": i, "code": f"M-{i}"},
            )
        c.execute(text("DELETE FROM patient WHERE id = 3"))
        c.execute(
            text(
                "INSERT INTO audit_entry (at, actor_type, action, status, outcome, patient_id, "
                "resource) VALUES (CURRENT_TIMESTAMP, 'user', 'delete_patient', 204, 'success', "
                "7, 'patient:7')"
            )
        )


def _check_upgrade(url: str) -> None:
    migrate.upgrade(url, "0003")
    db = Database(url)
    try:
        _populate_at_0003(db)
        migrate.upgrade(url)
        head = ScriptDirectory.from_config(migrate.alembic_config(url)).get_current_head()
        assert migrate.current(url) == head
        first = _new_patient(db, "M-after")
        assert first == 8  # beyond every id the audit log has seen
        _delete(db, "patient", first)
        assert _new_patient(db, "M-later") == 9
    finally:
        db.dispose()


def test_migration_0004_on_populated_sqlite(tmp_path):
    _check_upgrade(f"sqlite:///{tmp_path / 'x.db'}")


@pytest.mark.postgres
def test_migration_0004_on_postgres(pg_url):
    _check_upgrade(pg_url)


@pytest.mark.postgres
def test_db_copy_carries_the_high_water_marks_into_postgres(client, database, pg_url):
    from backend.dbcopy import copy_database

    ids = [client.post("/api/v1/patients", json={"code": f"C-{i}"}).json()["id"] for i in range(3)]
    assert client.delete(f"/api/v1/patients/{ids[-1]}").status_code == 204
    copy_database(database.url, pg_url)
    target = Database(pg_url)
    try:
        assert _new_patient(target, "C-after") == ids[-1] + 1
    finally:
        target.dispose()


def test_db_copy_carries_the_high_water_marks_between_sqlite_files(client, database, tmp_path):
    from backend.dbcopy import copy_database

    ids = [client.post("/api/v1/patients", json={"code": f"S-{i}"}).json()["id"] for i in range(3)]
    assert client.delete(f"/api/v1/patients/{ids[-1]}").status_code == 204
    url = f"sqlite:///{tmp_path / 'copy.db'}"
    copy_database(database.url, url)
    target = Database(url)
    try:
        assert _new_patient(target, "S-after") == ids[-1] + 1
    finally:
        target.dispose()
