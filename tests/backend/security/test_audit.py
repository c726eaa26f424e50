"""The audit log: exactly the expected entries for reads, uploads, training, refusals and
sign-ins; filters; it outlives a deleted patient; nothing can change it."""

from __future__ import annotations

import datetime as dt

import pytest

from backend.db import AuditRow
from tests.backend.security.conftest import audit_rows, last_audit_id, upload
from tests.conftest import SAMPLES, TEST_ADMIN_PASSWORD


def only(database, after: int) -> AuditRow:  # noqa: ANN001
    rows = audit_rows(database, after)
    assert len(rows) == 1, [(r.action, r.status) for r in rows]
    return rows[0]


@pytest.fixture
def clinician(client, client_as, stored):
    c = client_as("clinician")
    assert (
        client.post(f"/api/v1/patients/{stored['patient']['id']}/access/{c.user_id}").status_code
        == 204
    )
    return c


def test_reading_traces_leaves_one_entry(clinician, stored, database):
    pid = stored["patient"]["id"]
    before = last_audit_id(database)
    r = clinician.get(f"/api/v1/patients/{pid}/traces", params={"task": "vertical"})
    assert r.status_code == 200
    e = only(database, before)
    assert (e.actor_type, e.actor_id, e.action, e.method) == (
        "user",
        clinician.user_id,
        "get_traces",
        "GET",
    )
    assert (e.patient_id, e.patient_code, e.status, e.outcome) == (pid, "P-TEST", 200, "success")
    assert e.request_id == r.headers["x-request-id"]
    assert e.path == f"/api/v1/patients/{pid}/traces" and e.resource == f"patient:{pid}"


def test_uploading_leaves_one_entry(clinician, stored, database):
    pid = stored["patient"]["id"]
    before = last_audit_id(database)
    content = (SAMPLES / "canonical-example.csv").read_bytes() + b"\n"  # not the stored file
    r = clinician.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": ("second.csv", content)},
        data={"task": "horizontal"},
    )
    assert r.status_code == 201, r.text
    e = only(database, before)
    assert (e.action, e.status, e.outcome, e.patient_id) == ("upload_session", 201, "success", pid)


def test_uploading_a_stored_file_again_leaves_one_entry(clinician, stored, database):
    pid = stored["patient"]["id"]
    before = last_audit_id(database)
    r = upload(clinician, pid, "again.csv")  # the bytes the fixture stored: a duplicate
    assert r.status_code == 200, r.text
    assert r.json()["duplicate"] is True
    assert r.json()["session"]["id"] == stored["session"]["id"]
    e = only(database, before)
    assert (e.action, e.status, e.outcome, e.patient_id) == ("upload_session", 200, "success", pid)


def test_an_answer_whose_entry_cannot_be_written_is_a_500(client, stored, database):
    from sqlalchemy import text

    with database.engine.begin() as conn:  # a real write failure: the log's table is gone
        conn.execute(text("DROP TABLE audit_entry"))
    r = client.get(f"/api/v1/sessions/{stored['session']['id']}")
    assert r.status_code == 500
    body = r.json()
    assert [e["code"] for e in body["errors"]] == ["internal_error"]
    assert body["request_id"] == r.headers["x-request-id"]
    assert body["request_id"] in body["errors"][0]["message"]
    assert "episodes" not in r.text  # the session was not sent unrecorded


def test_reading_a_session_records_its_patient(clinician, stored, database):
    sid = stored["session"]["id"]
    before = last_audit_id(database)
    assert clinician.get(f"/api/v1/sessions/{sid}/raw").status_code == 200
    e = only(database, before)
    assert (e.action, e.resource, e.patient_id) == (
        "raw_session",
        f"session:{sid}",
        stored["patient"]["id"],
    )


def test_training_leaves_one_entry(clinician, stored, database):
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes
    from tests.backend.training.conftest import TINY

    pid = stored["patient"]["id"]
    eps = simulate_episodes(["vertical"], [(20, 25), (30, 35)], episodes_per_pair=3, duration_s=6.0)
    r = clinician.post(
        f"/api/v1/patients/{pid}/sessions", files={"file": ("sim.csv", to_canonical_csv(eps))}
    )
    assert r.status_code == 201, r.text
    before = last_audit_id(database)
    r = clinician.post(f"/api/v1/patients/{pid}/models", json={"scope": "vertical", "config": TINY})
    assert r.status_code == 202, r.text
    e = only(database, before)
    assert (e.action, e.status, e.outcome, e.patient_id) == ("start_training", 202, "success", pid)
    assert e.actor_id == clinician.user_id


def test_a_refused_patient_leaves_one_denied_entry(client_as, stored, database):
    c = client_as("viewer")
    pid = stored["patient"]["id"]
    before = last_audit_id(database)
    assert c.get(f"/api/v1/patients/{pid}").status_code == 404
    e = only(database, before)
    assert (e.action, e.status, e.outcome) == ("get_patient", 404, "denied")
    assert (e.patient_id, e.patient_code, e.actor_id) == (pid, "P-TEST", c.user_id)
    # a patient that does not exist is a plain failure, not a refusal
    before = last_audit_id(database)
    assert c.get("/api/v1/patients/999999").status_code == 404
    e = only(database, before)
    assert (e.outcome, e.patient_id) == ("failure", None)


def test_a_missing_scope_leaves_one_denied_entry(client_as, database):
    c = client_as("viewer")
    before = last_audit_id(database)
    assert c.post("/api/v1/patients", json={"code": "NOPE"}).status_code == 403
    e = only(database, before)
    assert (e.action, e.status, e.outcome) == ("create_patient", 403, "denied")


def test_sign_ins_leave_one_entry_each_and_never_the_password(anon_client, database):
    before = last_audit_id(database)
    r = anon_client.post("/api/v1/auth/login", json={"username": "Admin", "password": "not-it-123"})
    assert r.status_code == 401
    e = only(database, before)
    assert (e.action, e.actor_type, e.actor_id, e.actor_name) == (
        "login",
        "anonymous",
        None,
        "admin",
    )
    assert (e.status, e.outcome, e.patient_id) == (401, "failure", None)
    assert e.request_id == r.headers["x-request-id"]
    assert "not-it-123" not in str(vars(e))

    before = last_audit_id(database)
    r = anon_client.post(
        "/api/v1/auth/login", json={"username": "admin", "password": TEST_ADMIN_PASSWORD}
    )
    assert r.status_code == 200
    e = only(database, before)
    assert (e.action, e.actor_type, e.actor_id, e.outcome) == ("login", "user", 1, "success")
    assert r.json()["access_token"] not in str(vars(e)) and TEST_ADMIN_PASSWORD not in str(vars(e))


def test_no_credentials_leave_no_entry_bad_ones_a_denied_one(anon_client, database):
    before = last_audit_id(database)
    assert anon_client.get("/api/v1/patients").status_code == 401
    assert audit_rows(database, before) == []
    assert (
        anon_client.get("/api/v1/patients", headers={"X-API-Key": "exk_guess"}).status_code == 401
    )
    e = only(database, before)
    assert (e.actor_type, e.status, e.outcome) == ("anonymous", 401, "denied")
    assert "exk_guess" not in str(vars(e))


def test_creating_and_deleting_a_patient_keeps_its_entries(client, database):
    p = client.post("/api/v1/patients", json={"code": "GONE-1"}).json()
    assert upload(client, p["id"]).status_code == 201
    assert client.delete(f"/api/v1/patients/{p['id']}").status_code == 204
    got = client.get("/api/v1/audit", params={"patient": p["id"]}).json()
    assert [i["action"] for i in got["items"]] == [
        "delete_patient",
        "upload_session",
        "create_patient",
    ]
    assert {i["patient_code"] for i in got["items"]} == {"GONE-1"}
    assert client.get("/api/v1/audit", params={"patient_code": "GONE-1"}).json()["total"] == 3


def test_audit_filters_and_pages(client, client_as, stored, database):
    c = client_as("clinician")
    client.post(f"/api/v1/patients/{stored['patient']['id']}/access/{c.user_id}")
    for _ in range(3):
        c.get(f"/api/v1/patients/{stored['patient']['id']}")
    mine = client.get("/api/v1/audit", params={"actor": f"user:{c.user_id}"}).json()
    assert mine["total"] == 3 and {i["action"] for i in mine["items"]} == {"get_patient"}
    assert client.get("/api/v1/audit", params={"actor": "clinician1"}).json()["total"] == 3
    page = client.get("/api/v1/audit", params={"limit": 2, "offset": 1}).json()
    assert len(page["items"]) == 2 and page["total"] > 3
    ids = [i["id"] for i in client.get("/api/v1/audit").json()["items"]]
    assert ids == sorted(ids, reverse=True)
    now = dt.datetime.now(dt.UTC)
    future = (now + dt.timedelta(minutes=5)).isoformat()
    past = (now - dt.timedelta(minutes=5)).isoformat()
    assert client.get("/api/v1/audit", params={"since": future}).json()["total"] == 0
    assert client.get("/api/v1/audit", params={"until": past}).json()["total"] == 0
    everything = client.get("/api/v1/audit", params={"since": past, "until": future}).json()
    assert everything["total"] == len(audit_rows(database)) - 1  # not the request itself


def test_nothing_in_the_api_changes_or_deletes_entries(client, app, database):
    paths = {
        path: set(item)
        for path, item in app.openapi()["paths"].items()
        if path.startswith("/api/v1/audit")
    }
    assert paths == {"/api/v1/audit": {"get"}}
    assert client.get("/api/v1/audit").status_code == 200  # leaves an entry
    assert client.delete("/api/v1/audit").status_code == 405
    assert client.patch("/api/v1/audit/1", json={}).status_code in (404, 405)
    # and the ORM refuses to, should any code try
    assert audit_rows(database)
    with pytest.raises(PermissionError), database.session() as s:
        e = s.get(AuditRow, audit_rows(database)[0].id)
        e.outcome = "success"
        s.flush()
    with pytest.raises(PermissionError), database.session() as s:
        s.delete(s.get(AuditRow, audit_rows(database)[0].id))
        s.flush()
