"""Security headers on every answer, the docs page offline under the CSP, hostile text as data."""

from __future__ import annotations

import re

import pytest

from tests.backend.security.conftest import upload


def assert_headers(r) -> None:  # noqa: ANN001
    csp = r.headers["content-security-policy"]
    directives = dict(d.strip().split(" ", 1) for d in csp.split(";"))
    assert "'unsafe-inline'" not in directives["script-src"]
    assert "'unsafe-eval'" not in directives["script-src"]
    assert directives["frame-ancestors"] == "'none'"
    assert r.headers["x-frame-options"] == "DENY"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["referrer-policy"] == "no-referrer"


@pytest.mark.parametrize(
    "method,path",
    [
        ("GET", "/"),
        ("GET", "/api/v1/health"),
        ("GET", "/api/v1/patients"),
        ("GET", "/api/v1/nowhere"),
        ("GET", "/api/docs"),
        ("GET", "/api/v1/openapi.json"),
        ("POST", "/api/v1/auth/login"),
    ],
)
def test_every_answer_has_the_security_headers(anon_client, method, path):
    r = anon_client.request(method, path)
    assert_headers(r)


def test_api_answers_are_not_cached(client):
    r = client.get("/api/v1/patients")
    assert r.headers["cache-control"] == "no-store"


def test_a_413_and_a_500_have_the_headers_too(settings, database, monkeypatch):
    from fastapi.testclient import TestClient

    from backend import patients
    from backend.app import create_app
    from tests.conftest import session_headers

    small = settings.model_copy(update={"max_upload_mb": 0.01})
    with TestClient(create_app(small, database), raise_server_exceptions=False) as c:
        c.headers.update(session_headers(database))
        pid = c.post("/api/v1/patients", json={"code": "P413"}).json()["id"]
        r = c.post(f"/api/v1/patients/{pid}/sessions", files={"file": ("a.csv", b"x" * 200_000)})
        assert r.status_code == 413
        assert_headers(r)

        def boom(*a, **k):  # noqa: ANN002, ANN003, ANN202
            raise RuntimeError("secret detail")

        monkeypatch.setattr(patients, "get_all_patients", boom)
        r = c.get("/api/v1/patients")
        assert r.status_code == 500 and "secret detail" not in r.text
        assert_headers(r)


@pytest.mark.slow
def test_the_docs_page_runs_offline_under_the_csp(anon_client):
    page = anon_client.get("/api/docs")
    assert page.status_code == 200
    assert_headers(page)
    html = page.text
    assert "<script>" not in html.replace(" ", "") and not re.search(
        r"<script(?![^>]*\bsrc=)", html
    )
    assert "cdn" not in html.lower() and "http" not in html
    for src in re.findall(r'(?:src|href)="([^"]+)"', html):
        assert src.startswith("/"), src
        asset = anon_client.get(src)
        assert asset.status_code == 200, src
        assert len(asset.content) > 100
    init = anon_client.get("/api/docs/init.js").text
    assert "SwaggerUIBundle(" in init and "/api/v1/openapi.json" in init


def test_the_schema_declares_the_credentials(app):
    schemes = app.openapi()["components"]["securitySchemes"]
    assert {s["type"] for s in schemes.values()} == {"http", "apiKey"}
    assert {s.get("name") for s in schemes.values()} >= {"X-API-Key", "exotune_session"}


PAYLOADS = [
    "<script>alert(1)</script>",
    '"><img src=x onerror=alert(1)>',
    "javascript:alert(1)",
    "</textarea><svg/onload=alert(1)>",
    "{{7*7}}${7*7}",
    "'; DROP TABLE patient; --",
]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_hostile_codes_and_notes_come_back_unchanged_as_json(client, payload):
    code = payload[:64]
    r = client.post("/api/v1/patients", json={"code": code, "notes": payload})
    assert r.status_code == 201, r.text
    assert r.headers["content-type"] == "application/json"
    p = r.json()
    assert (p["code"], p["notes"]) == (code.strip(), payload)
    got = client.get(f"/api/v1/patients/{p['id']}")
    assert got.headers["content-type"] == "application/json"
    assert (got.json()["code"], got.json()["notes"]) == (code.strip(), payload)
    listed = client.get("/api/v1/patients", params={"q": code[:10]}).json()
    assert code.strip() in [i["code"] for i in listed["items"]]


def test_a_hostile_file_name_is_data_and_only_for_those_who_may_read_the_patient(
    client, client_as, patient
):
    name = "<img src=x onerror=alert(1)> Jane Doe.csv"
    r = upload(client, patient["id"], name=name)
    assert r.status_code == 201 and r.json()["file_name"] == name
    sid = r.json()["id"]
    raw = client.get(f"/api/v1/sessions/{sid}/raw")
    assert raw.headers["content-type"] == "application/octet-stream"
    assert "Jane" not in raw.headers["content-disposition"]  # the original name stays in the JSON
    outsider = client_as("clinician")
    for url in (f"/api/v1/sessions/{sid}", f"/api/v1/sessions/{sid}/raw"):
        r = outsider.get(url)
        assert r.status_code == 404 and "Jane" not in r.text
