"""Patients over REST, and the error shape every failure shares."""

from __future__ import annotations


def test_health_needs_nothing_and_names_the_database(client):
    r = client.get("/api/v1/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["database"] == "sqlite"
    assert r.headers["x-request-id"]


def test_create_read_update_list_delete(client):
    r = client.post("/api/v1/patients", json={"code": "  P-001 ", "notes": "left side"})
    assert r.status_code == 201
    p = r.json()
    assert p["code"] == "P-001" and p["notes"] == "left side" and p["sessions"] == 0
    assert client.get(f"/api/v1/patients/{p['id']}").json()["code"] == "P-001"
    r = client.patch(f"/api/v1/patients/{p['id']}", json={"notes": None})
    assert r.status_code == 200 and r.json()["notes"] is None and r.json()["code"] == "P-001"
    client.post("/api/v1/patients", json={"code": "Q-002"})
    listing = client.get("/api/v1/patients", params={"q": "P-", "limit": 10}).json()
    assert listing["total"] == 1 and [i["code"] for i in listing["items"]] == ["P-001"]
    assert client.get("/api/v1/patients").json()["total"] == 2
    assert client.delete(f"/api/v1/patients/{p['id']}").status_code == 204
    r = client.get(f"/api/v1/patients/{p['id']}")
    assert r.status_code == 404
    body = r.json()
    assert (
        body["errors"][0]["code"] == "not_found" and body["request_id"] == r.headers["x-request-id"]
    )


def test_duplicate_code_is_a_conflict_naming_the_column(client):
    client.post("/api/v1/patients", json={"code": "P-1"})
    r = client.post("/api/v1/patients", json={"code": "P-1"})
    assert r.status_code == 409
    assert r.json()["errors"][0]["column"] == "code"


def test_invalid_bodies_list_every_problem(client):
    r = client.post("/api/v1/patients", json={"code": "", "notes": 5, "extra": 1})
    assert r.status_code == 422
    cols = {e["column"] for e in r.json()["errors"]}
    assert {"code", "notes", "extra"} <= cols
    assert client.get("/api/v1/patients", params={"limit": 0}).status_code == 422
    assert client.get("/api/v1/patients/abc").status_code == 422


def test_script_payloads_come_back_unchanged_as_data(client):
    payload = '<script>alert("x")</script><img src=x onerror=alert(1)>'
    r = client.post("/api/v1/patients", json={"code": "X<b>1</b>", "notes": payload})
    assert r.status_code == 201
    got = client.get(f"/api/v1/patients/{r.json()['id']}")
    assert got.headers["content-type"].startswith("application/json")
    assert got.json()["notes"] == payload and got.json()["code"] == "X<b>1</b>"


def test_unknown_route_and_method_use_the_error_shape(client):
    r = client.get("/api/v1/nothing-here")
    assert r.status_code == 404 and r.json()["errors"][0]["code"] == "not_found"
    r = client.put("/api/v1/patients")
    assert r.status_code == 405 and "errors" in r.json()


def test_openapi_documents_every_route_with_a_summary_and_error_responses(client):
    spec = client.get("/api/v1/openapi.json").json()
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            assert op.get("summary") or op.get("description"), f"{method} {path} has no docstring"
            if path != "/api/v1/health":
                codes = set(op["responses"])
                assert codes & {"401", "404", "422"}, f"{method} {path} documents no 4xx"
    assert "ErrorResponse" in spec["components"]["schemas"]
