"""Who may do what: each role and each API-key scope against each class of endpoint, and
patient access (a patient the caller may not see answers exactly like a missing one)."""

from __future__ import annotations

import itertools

import pytest

from backend.auth.scopes import KEY_SCOPES
from tests.backend.security.conftest import upload

_codes = itertools.count()

#: (name, method, url, scope it needs, request kwargs). Writes aim at ids that do not
#: exist where they would destroy something: allowed -> 404, refused -> 403 (the guard
#: decides before any validator runs).
ENDPOINTS = [
    ("list patients", "GET", "/api/v1/patients", "patients:read", {}),
    ("read patient", "GET", "/api/v1/patients/{pid}", "patients:read", {}),
    ("traces", "GET", "/api/v1/patients/{pid}/traces?task=vertical", "patients:read", {}),
    ("summary", "GET", "/api/v1/patients/{pid}/summary?task=vertical", "patients:read", {}),
    ("create patient", "POST", "/api/v1/patients", "patients:write", {"json": "new-patient"}),
    (
        "update patient",
        "PATCH",
        "/api/v1/patients/{pid}",
        "patients:write",
        {"json": {"notes": "n"}},
    ),
    ("delete patient", "DELETE", "/api/v1/patients/999999", "patients:write", {}),
    ("list sessions", "GET", "/api/v1/patients/{pid}/sessions", "sessions:read", {}),
    ("read session", "GET", "/api/v1/sessions/{sid}", "sessions:read", {}),
    ("raw file", "GET", "/api/v1/sessions/{sid}/raw", "sessions:read", {}),
    ("samples", "GET", "/api/v1/episodes/{eid}/samples", "sessions:read", {}),
    ("upload", "POST", "/api/v1/patients/{pid}/sessions", "sessions:write", {"upload": True}),
    ("delete session", "DELETE", "/api/v1/sessions/999999", "sessions:write", {}),
    ("list jobs", "GET", "/api/v1/patients/{pid}/jobs", "models:read", {}),
    ("cancel job", "POST", "/api/v1/jobs/999999/cancel", "models:write", {}),
    ("train", "POST", "/api/v1/patients/999999/models", "models:write", {"json": {"scope": "all"}}),
    ("list models", "GET", "/api/v1/patients/{pid}/models", "models:read", {}),
    ("read model", "GET", "/api/v1/models/999999", "models:read", {}),
    (
        "recommendations",
        "GET",
        "/api/v1/patients/{pid}/recommendations",
        "recommendations:read",
        {},
    ),
    (
        "policy",
        "POST",
        "/api/v1/models/999999/policy",
        "policy:read",
        {"json": {"states": [[30.0, 10.0, 5.0]]}},
    ),
    ("list applied", "GET", "/api/v1/patients/{pid}/applied", "recommendations:read", {}),
    ("list preferences", "GET", "/api/v1/patients/{pid}/preferences", "sessions:read", {}),
    (
        "record preference",
        "POST",
        "/api/v1/patients/{pid}/preferences",
        "sessions:write",
        {"json": {"task": "vertical", "better": [20, 25], "worse": [25, 25]}},
    ),
    (
        "delete preference",
        "DELETE",
        "/api/v1/patients/{pid}/preferences/999999",
        "sessions:write",
        {},
    ),
    (
        "proposals",
        "POST",
        "/api/v1/patients/{pid}/proposals",
        "recommendations:read",
        {"json": {"task": "vertical", "count": 1}},
    ),
    ("report", "GET", "/api/v1/patients/{pid}/report?format=html", "recommendations:read", {}),
    ("fhir export", "GET", "/api/v1/patients/{pid}/fhir", "recommendations:read", {}),
    (
        "read objective",
        "GET",
        "/api/v1/patients/{pid}/objective?task=vertical",
        "recommendations:read",
        {},
    ),
    (
        "set objective",
        "PUT",
        "/api/v1/patients/{pid}/objective",
        "models:write",
        {"json": {"task": "vertical", "preset": "balanced"}},
    ),
    (
        "record applied",
        "POST",
        "/api/v1/patients/{pid}/applied",
        "patients:write",
        {
            "json": {
                "task": "vertical",
                "biceps_threshold": 20,
                "triceps_threshold": 25,
                "source": "manual",
            }
        },
    ),
    ("list users", "GET", "/api/v1/users", "users:admin", {}),
    (
        "create user",
        "POST",
        "/api/v1/users",
        "users:admin",
        {"json": {"username": "", "password": "", "role": "viewer"}},
    ),
    ("grant access", "POST", "/api/v1/patients/{pid}/access/999999", "users:admin", {}),
    ("list keys", "GET", "/api/v1/api-keys", "keys:admin", {}),
    ("create key", "POST", "/api/v1/api-keys", "keys:admin", {"json": {"name": "", "scopes": []}}),
    ("audit", "GET", "/api/v1/audit", "audit:read", {}),
]
IDS = [e[0] for e in ENDPOINTS]

READS = {"patients:read", "sessions:read", "models:read", "recommendations:read", "policy:read"}
WRITES = {"patients:write", "sessions:write", "models:write"}
ADMIN = {"users:admin", "keys:admin", "audit:read"}
#: Written out, not derived from backend/auth/scopes.py, so the test checks the table.
ROLE_ALLOWED = {"viewer": READS, "clinician": READS | WRITES, "admin": READS | WRITES | ADMIN}


def call(c, stored, method, url, kwargs):  # noqa: ANN001, ANN201
    url = url.format(
        pid=stored["patient"]["id"], sid=stored["session"]["id"], eid=stored["episode"]["id"]
    )
    if kwargs.get("upload"):
        return upload(c, stored["patient"]["id"])
    body = kwargs.get("json")
    if body == "new-patient":
        body = {"code": f"NEW-{next(_codes)}"}
    return c.request(method, url, json=body)


def check(r, allowed: bool, what: str) -> None:  # noqa: ANN001
    if allowed:
        assert r.status_code not in (401, 403), (what, r.status_code, r.text)
        assert r.status_code < 500, (what, r.text)
    else:
        assert r.status_code == 403, (what, r.status_code, r.text)
        assert r.json()["errors"][0]["code"] == "forbidden"


@pytest.mark.parametrize("role", ["viewer", "clinician", "admin"])
def test_roles_against_every_endpoint_class(role, client_as, client, stored):
    c = client_as(role)
    assert (
        client.post(f"/api/v1/patients/{stored['patient']['id']}/access/{c.user_id}").status_code
        == 204
    )
    for name, method, url, scope, kwargs in ENDPOINTS:
        check(call(c, stored, method, url, kwargs), scope in ROLE_ALLOWED[role], f"{role}: {name}")


@pytest.mark.parametrize("scope", KEY_SCOPES)
@pytest.mark.slow
def test_each_key_scope_allows_exactly_its_endpoints(scope, key_client, stored):
    c = key_client([scope])
    for name, method, url, needed, kwargs in ENDPOINTS:
        check(call(c, stored, method, url, kwargs), needed == scope, f"key {scope}: {name}")


def test_a_key_with_several_scopes_has_their_union(key_client, stored):
    c = key_client(["patients:read", "sessions:write"])
    for name, method, url, needed, kwargs in ENDPOINTS:
        allowed = needed in ("patients:read", "sessions:write")
        check(call(c, stored, method, url, kwargs), allowed, f"key: {name}")


def test_keys_cannot_hold_admin_scopes(client):
    for scope in ("users:admin", "keys:admin", "admin", "patients:*"):
        r = client.post("/api/v1/api-keys", json={"name": "x", "scopes": [scope]})
        assert r.status_code == 422, (scope, r.text)


# --- patient access --------------------------------------------------------------------------


def _missing_like(r, kind: str, ident: int) -> None:  # noqa: ANN001
    assert r.status_code == 404, r.text
    assert r.json()["errors"] == [
        {"code": "not_found", "message": f"{kind} {ident} does not exist"}
    ]


@pytest.mark.parametrize("role", ["clinician", "viewer"])
def test_a_patient_without_access_is_refused_like_a_missing_one(role, client_as, stored):
    c = client_as(role)
    pid, sid, eid = stored["patient"]["id"], stored["session"]["id"], stored["episode"]["id"]
    assert c.get("/api/v1/patients").json() == {"items": [], "total": 0}
    _missing_like(c.get(f"/api/v1/patients/{pid}"), "patient", pid)
    _missing_like(c.get("/api/v1/patients/999999"), "patient", 999999)
    _missing_like(c.get(f"/api/v1/patients/{pid}/traces?task=vertical"), "patient", pid)
    _missing_like(c.get(f"/api/v1/sessions/{sid}"), "session", sid)
    _missing_like(c.get(f"/api/v1/sessions/{sid}/raw"), "session", sid)
    _missing_like(c.get(f"/api/v1/episodes/{eid}/samples"), "episode", eid)
    _missing_like(c.get(f"/api/v1/patients/{pid}/models"), "patient", pid)


def test_grant_and_revoke_access(client, client_as, stored):
    c = client_as("viewer")
    pid, sid = stored["patient"]["id"], stored["session"]["id"]
    assert c.get(f"/api/v1/sessions/{sid}").status_code == 404
    assert client.post(f"/api/v1/patients/{pid}/access/{c.user_id}").status_code == 204
    assert (
        client.post(f"/api/v1/patients/{pid}/access/{c.user_id}").status_code == 204
    )  # idempotent
    assert c.get(f"/api/v1/sessions/{sid}").status_code == 200
    raw = c.get(f"/api/v1/sessions/{sid}/raw")
    assert raw.status_code == 200 and raw.content.startswith(b"time_s")
    assert c.get("/api/v1/patients").json()["total"] == 1
    access = client.get(f"/api/v1/patients/{pid}/access").json()
    assert [(a["user_id"], a["role"]) for a in access["items"]] == [(c.user_id, "viewer")]
    # a viewer may read, never write, even a patient it can see
    assert c.patch(f"/api/v1/patients/{pid}", json={"notes": "x"}).status_code == 403
    assert client.delete(f"/api/v1/patients/{pid}/access/{c.user_id}").status_code == 204
    assert c.get(f"/api/v1/sessions/{sid}").status_code == 404
    assert c.get("/api/v1/patients").json()["total"] == 0


def test_a_clinician_sees_the_patients_it_created_and_no_others(client, client_as):
    a, b = client_as("clinician"), client_as("clinician")
    pa = a.post("/api/v1/patients", json={"code": "MINE-A"}).json()
    pb = b.post("/api/v1/patients", json={"code": "MINE-B"}).json()
    assert upload(a, pa["id"]).status_code == 201
    assert [p["code"] for p in a.get("/api/v1/patients").json()["items"]] == ["MINE-A"]
    assert [p["code"] for p in b.get("/api/v1/patients").json()["items"]] == ["MINE-B"]
    assert a.get(f"/api/v1/patients/{pb['id']}").status_code == 404
    assert upload(b, pa["id"]).status_code == 404
    assert b.delete(f"/api/v1/patients/{pa['id']}").status_code == 404
    assert a.get(f"/api/v1/patients/{pa['id']}").status_code == 200
    # the admin sees both; the creator's access is listed without a granting admin
    assert client.get("/api/v1/patients").json()["total"] == 2
    [grant] = client.get(f"/api/v1/patients/{pa['id']}/access").json()["items"]
    assert grant["user_id"] == a.user_id and grant["granted_by"] is None


def test_keys_see_every_patient_within_their_scopes(client_as, key_client):
    a = client_as("clinician")
    p = a.post("/api/v1/patients", json={"code": "KEY-SEES"}).json()
    k = key_client(["patients:read"])
    assert k.get(f"/api/v1/patients/{p['id']}").status_code == 200
    assert k.get("/api/v1/patients").json()["total"] == 1
    assert k.patch(f"/api/v1/patients/{p['id']}", json={"notes": "x"}).status_code == 403


def test_admin_only_resources_refuse_other_roles(client_as):
    for role in ("clinician", "viewer"):
        c = client_as(role)
        for method, url in (
            ("GET", "/api/v1/users"),
            ("POST", "/api/v1/users"),
            ("PATCH", "/api/v1/users/1"),
            ("GET", "/api/v1/api-keys"),
            ("POST", "/api/v1/api-keys"),
            ("DELETE", "/api/v1/api-keys/1"),
            ("GET", "/api/v1/audit"),
        ):
            assert c.request(method, url).status_code == 403, (role, method, url)
