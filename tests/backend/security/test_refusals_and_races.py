"""Refusals on a patient's routes land in its audit trail; an upload racing a delete is a 404."""

from __future__ import annotations

import pytest
from sqlalchemy import event, text

from tests.backend.security.conftest import audit_rows, last_audit_id, upload
from tests.conftest import table_counts


def test_a_viewers_403_on_a_patient_route_carries_the_patient(client, client_as, stored, database):
    pid = stored["patient"]["id"]
    v = client_as("viewer")
    assert client.post(f"/api/v1/patients/{pid}/access/{v.user_id}").status_code == 204
    after = last_audit_id(database)
    assert v.patch(f"/api/v1/patients/{pid}", json={"notes": "x"}).status_code == 403
    assert v.delete(f"/api/v1/patients/{pid}").status_code == 403
    rows = audit_rows(database, after)
    assert [(e.status, e.patient_id, e.patient_code) for e in rows] == [
        (403, pid, "P-TEST"),
        (403, pid, "P-TEST"),
    ]
    # and the patient filter of the audit API finds them
    found = client.get(f"/api/v1/audit?patient_id={pid}&limit=500").json()["items"]
    assert {e["id"] for e in found} >= {e.id for e in rows}


def test_a_csrf_refusal_and_a_bad_key_on_a_patient_route_carry_the_patient(
    anon_client, stored, database
):
    from tests.conftest import TEST_ADMIN_PASSWORD

    pid = stored["patient"]["id"]
    r = anon_client.post(
        "/api/v1/auth/login", json={"username": "admin", "password": TEST_ADMIN_PASSWORD}
    )
    assert r.status_code == 200
    after = last_audit_id(database)
    assert anon_client.patch(f"/api/v1/patients/{pid}", json={"notes": "x"}).status_code == 403
    anon_client.cookies.clear()
    bad = {"X-API-Key": "exk_" + "x" * 40}
    assert anon_client.get(f"/api/v1/patients/{pid}", headers=bad).status_code == 401
    rows = audit_rows(database, after)
    assert [(e.status, e.patient_id) for e in rows] == [(403, pid), (401, pid)]


def test_an_upload_racing_the_patients_delete_is_a_404_and_stores_nothing(
    client, patient, database
):
    """The patient is deleted (and committed) just before the upload's first insert."""
    _race_upload_with_delete(client, patient, database)


@pytest.mark.postgres
def test_the_same_race_on_postgres(settings, pg_url):
    from fastapi.testclient import TestClient

    from backend import migrate
    from backend.app import create_app
    from backend.auth import service
    from backend.db import Database
    from tests.conftest import TEST_ADMIN_PASSWORD, session_headers

    migrate.upgrade(pg_url)
    db = Database(pg_url)
    try:
        with db.session() as s:
            service.create_user("admin", TEST_ADMIN_PASSWORD, "admin", db=s)
        pg_settings = settings.model_copy(update={"database_url": pg_url})
        with TestClient(create_app(pg_settings, db), raise_server_exceptions=False) as c:
            c.headers.update(session_headers(db))
            p = c.post("/api/v1/patients", json={"code": "RACE-PG"}).json()
            _race_upload_with_delete(c, p, db)
    finally:
        db.dispose()


def _race_upload_with_delete(client, patient, database) -> None:  # noqa: ANN001
    from backend.db import Database

    other = Database(database.url)
    fired = []

    def delete_first(conn, cursor, statement, *_):  # noqa: ANN001, ANN002
        if not fired and statement.lstrip().upper().startswith(
            ("INSERT INTO SESSION ", 'INSERT INTO "SESSION"')
        ):
            fired.append(True)
            with other.engine.begin() as c:
                c.execute(text("DELETE FROM patient WHERE id = :id"), {"id": patient["id"]})

    event.listen(database.engine, "before_cursor_execute", delete_first)
    try:
        r = upload(client, patient["id"])
    finally:
        event.remove(database.engine, "before_cursor_execute", delete_first)
        other.dispose()
    assert fired
    assert r.status_code == 404, r.text
    assert r.json()["errors"][0]["message"] == f"patient {patient['id']} does not exist"
    assert all(n == 0 for n in table_counts(database).values()), table_counts(database)


@pytest.fixture
def objects(client, stored, database, settings) -> dict:
    """A session, an episode, a job and a model (trained by the real runner) of one patient."""
    from backend.ingest.writers import to_canonical_csv
    from backend.training.runner import run_job
    from models.simulator import simulate_episodes
    from tests.backend.training.conftest import TINY

    pid = stored["patient"]["id"]
    eps = simulate_episodes(["vertical"], [(20, 25), (30, 35)], episodes_per_pair=3, duration_s=6.0)
    r = client.post(
        f"/api/v1/patients/{pid}/sessions", files={"file": ("sim.csv", to_canonical_csv(eps))}
    )
    assert r.status_code == 201, r.text
    r = client.post(f"/api/v1/patients/{pid}/models", json={"scope": "vertical", "config": TINY})
    assert r.status_code == 202, r.text
    [job] = r.json()["jobs"]
    assert run_job(database, settings, job["id"]) == "succeeded"
    model_id = client.get(f"/api/v1/jobs/{job['id']}").json()["model_id"]
    assert model_id is not None
    return {
        "patient": pid,
        "session": stored["session"]["id"],
        "episode": stored["episode"]["id"],
        "job": job["id"],
        "model": model_id,
    }


def test_refusals_on_a_patients_objects_carry_the_patient(objects, client_as, key_client, database):
    pid = objects["patient"]
    viewer = client_as("viewer")  # no grant: may not see the patient, may not write at all
    nokey = key_client(["patients:read"])  # sees every patient, may read no model
    s, e, j, m = (objects[k] for k in ("session", "episode", "job", "model"))
    calls = [
        # 403: the scope is missing (the guard refuses before the object is looked up)
        (viewer, "DELETE", f"/api/v1/sessions/{s}", None, 403),
        (viewer, "POST", f"/api/v1/episodes/{e}/ratings", {"rating": 3}, 403),
        (viewer, "POST", f"/api/v1/jobs/{j}/cancel", None, 403),
        (nokey, "GET", f"/api/v1/models/{m}", None, 403),
        # 404: the scope is there but the patient may not be seen
        (viewer, "GET", f"/api/v1/sessions/{s}", None, 404),
        (viewer, "GET", f"/api/v1/episodes/{e}/samples", None, 404),
        (viewer, "GET", f"/api/v1/jobs/{j}", None, 404),
        (viewer, "GET", f"/api/v1/models/{m}", None, 404),
    ]
    for c, method, path, body, status in calls:
        after = last_audit_id(database)
        r = c.request(method, path, json=body)
        assert r.status_code == status, (path, r.text)
        rows = audit_rows(database, after)
        assert [(e.status, e.outcome, e.patient_id, e.patient_code) for e in rows] == [
            (status, "denied", pid, "P-TEST")
        ], path


def test_a_refusal_on_a_missing_object_names_no_patient(client_as, database):
    viewer = client_as("viewer")
    after = last_audit_id(database)
    assert viewer.delete("/api/v1/sessions/999999").status_code == 403
    [row] = audit_rows(database, after)
    assert (row.status, row.patient_id, row.resource) == (403, None, "session:999999")
