"""No route without the guard: every route in the OpenAPI schema but health and login answers 401
without credentials, and every /api/v1 route has the guard and a scope rule.

The routes come from the generated schema and the app's route table, so a route
added later is covered without anyone remembering.
"""

from __future__ import annotations

import re

import pytest

from backend.auth.scopes import UNMAPPED, scope_for

PUBLIC = {("GET", "/api/v1/health"), ("POST", "/api/v1/auth/login")}


def operations(app) -> list[tuple[str, str]]:  # noqa: ANN001
    schema = app.openapi()
    return [
        (method.upper(), path)
        for path, item in schema["paths"].items()
        for method in item
        if method in ("get", "put", "post", "patch", "delete", "head")
    ]


def test_the_schema_has_the_expected_public_operations_only(app):
    ops = operations(app)
    assert len(ops) > 30
    assert set(ops) >= PUBLIC


def test_every_operation_but_health_and_login_needs_credentials(app, anon_client):
    checked = 0
    for method, path in operations(app):
        if (method, path) in PUBLIC:
            continue
        url = re.sub(r"\{[^}]+\}", "1", path)
        r = anon_client.request(method, url)
        assert r.status_code == 401, (method, path, r.status_code, r.text)
        body = r.json()
        assert body["errors"][0]["code"] == "unauthorized" and body["request_id"]
        assert r.headers["www-authenticate"].startswith("Bearer")
        checked += 1
    assert checked >= 30


@pytest.mark.parametrize(
    "headers",
    [
        {"Authorization": "Bearer exs_not-a-real-token"},
        {"Authorization": "Bearer exk_not-a-real-key"},
        {"Authorization": "Basic YWRtaW46YWRtaW4="},
        {"Authorization": "Bearer"},
        {"X-API-Key": "exk_nope"},
        {"Cookie": "exotune_session=exs_nope"},
    ],
)
def test_bad_credentials_are_401(anon_client, headers):
    r = anon_client.get("/api/v1/patients", headers=headers)
    assert r.status_code == 401, r.text


def test_health_and_login_are_public(anon_client):
    assert anon_client.get("/api/v1/health").status_code == 200
    r = anon_client.post("/api/v1/auth/login", json={"username": "nobody", "password": "x" * 12})
    assert r.status_code == 401


def test_every_operation_has_a_scope_rule(app):
    schema = app.openapi()
    checked = 0
    for path, item in schema["paths"].items():
        for method, op in item.items():
            if (method.upper(), path) in PUBLIC:
                continue
            needed = scope_for(method, path, op.get("tags", []))
            assert needed != UNMAPPED, (
                f"{method} {path} (tags {op.get('tags')}) has no rule in backend/auth/scopes.py"
            )
            checked += 1
    assert checked >= 30


def test_an_unmapped_route_is_refused_to_everyone(app, client):
    """A route whose tag has no scope rule: even the admin gets 403 (fail closed)."""
    from fastapi import APIRouter

    from backend.api.deps import API_DEPENDENCIES

    r = APIRouter(prefix="/api/v1", dependencies=API_DEPENDENCIES, tags=["brand-new"])

    @r.get("/brand-new")
    def brand_new() -> dict:
        return {"ok": True}

    app.include_router(r)
    assert client.get("/api/v1/brand-new").status_code == 403


def test_policy_is_a_read_though_a_post():
    assert scope_for("POST", "/api/v1/models/{model_id}/policy", ["policy"]) == "policy:read"
    assert scope_for("POST", "/api/v1/patients/{patient_id}/models", ["jobs"]) == "models:write"
    assert scope_for("GET", "/api/v1/patients/{patient_id}/traces", ["analysis"]) == "patients:read"
    assert (
        scope_for("POST", "/api/v1/patients/{patient_id}/applied", ["applied"]) == "patients:write"
    )
    assert (
        scope_for("GET", "/api/v1/patients/{patient_id}/applied", ["applied"])
        == "recommendations:read"
    )


def test_every_guarded_operation_documents_401_and_403(app):
    schema = app.openapi()
    for path, item in schema["paths"].items():
        for method, op in item.items():
            if (method.upper(), path) in PUBLIC or method not in ("get", "post", "patch", "delete"):
                continue
            assert {"401", "403"} <= set(op["responses"]), (method, path)
            assert op.get("security"), (method, path)
