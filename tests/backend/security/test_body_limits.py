"""JSON bodies are bounded and their callers admitted before they are read: against a real
uvicorn server, a raw socket declares a body and sends only pieces of it, slowly; the
answer must come after a few pieces, not after the whole body."""

from __future__ import annotations

import itertools
import json

import httpx
import pytest

from backend.app import BOUND_KEY, JSON_BODY_LIMIT
from bench.bench_limits import post_raw
from tests.backend.security.test_live_server import live_server
from tests.conftest import session_headers

PIECE = 16 * 1024
TIMEOUT = 20.0
JSON = "application/json"


def pieces(n: int = 40):
    """A JSON document's start, then ``n`` pieces of filler: never a complete body (a server
    that waits for it gets no more, and the client gives up after ``TIMEOUT``)."""
    yield b'{"code": "'
    yield from itertools.repeat(b"x" * PIECE, n)


@pytest.fixture
def live(settings, database, make_user):
    make_user("viewer", "vera")
    with live_server(settings, database) as base:
        yield base, session_headers(database), session_headers(database, "vera")


def errors_of(r: dict) -> list[str]:
    return [e["code"] for e in json.loads(r["body"])["errors"]]


@pytest.mark.parametrize("declared", [900_000, 157_286_400])
def test_an_anonymous_json_body_is_refused_before_it_is_read(live, declared):
    base, _, _ = live
    r = post_raw(
        base,
        "/api/v1/patients",
        {},
        declared,
        pieces(),
        pause_s=0.2,
        content_type=JSON,
        timeout=TIMEOUT,
    )
    assert r["status"] == 401, r
    assert errors_of(r) == ["unauthorized"]
    assert r["sent"] <= 8 * PIECE, r["sent"]  # of the 40 sent before giving up


def test_a_missing_scope_is_refused_before_the_body_is_read(live):
    base, _, viewer = live
    r = post_raw(
        base,
        "/api/v1/patients",
        viewer,
        900_000,
        pieces(),
        pause_s=0.2,
        content_type=JSON,
        timeout=TIMEOUT,
    )
    assert r["status"] == 403, r
    assert r["sent"] <= 8 * PIECE, r["sent"]


@pytest.mark.parametrize("path", ["/api/v1/auth/login", "/api/v1/patients"])
def test_a_declared_length_past_the_bound_is_a_413_before_the_body_is_read(live, path):
    base, admin, _ = live
    headers = admin if path == "/api/v1/patients" else {}
    r = post_raw(
        base, path, headers, 157_286_400, pieces(), pause_s=0.2, content_type=JSON, timeout=TIMEOUT
    )
    assert r["status"] == 413, r
    assert errors_of(r) == ["too_large"]
    assert "1 MiB" in json.loads(r["body"])["errors"][0]["message"]
    assert r["sent"] <= 8 * PIECE, r["sent"]


def test_a_chunked_body_is_refused_once_it_passes_the_bound(live):
    base, _, _ = live
    r = post_raw(
        base,
        "/api/v1/auth/login",
        {},
        0,
        pieces(2 * JSON_BODY_LIMIT // PIECE),
        pause_s=0.05,
        content_type=JSON,
        chunked=True,
        timeout=TIMEOUT,
    )
    assert r["status"] == 413, r
    assert errors_of(r) == ["too_large"]
    # counted as it came: refused within a few pieces past the bound, not at the end
    assert JSON_BODY_LIMIT <= r["sent"] <= JSON_BODY_LIMIT + 8 * PIECE, r["sent"]


def test_bodies_within_the_bound_still_work(live):
    base, admin, _ = live
    notes = "n" * 9_000
    r = httpx.post(f"{base}/api/v1/patients", json={"code": "B1", "notes": notes}, headers=admin)
    assert r.status_code == 201, r.text
    r = httpx.post(f"{base}/api/v1/patients", content=b"x" * (JSON_BODY_LIMIT + 1), headers=admin)
    assert r.status_code == 413 and r.json()["errors"][0]["code"] == "too_large"


def test_the_schema_states_each_json_bound_and_its_413(app):
    schema = app.openapi()
    bodies = 0
    for path, ops in schema["paths"].items():
        for method, op in ops.items():
            content = op.get("requestBody", {}).get("content", {})
            if JSON in content:
                bodies += 1
                assert op.get(BOUND_KEY) == JSON_BODY_LIMIT, (method, path)
                assert "413" in op["responses"], (method, path)
    assert bodies >= 10
    login = schema["paths"]["/api/v1/auth/login"]["post"]
    assert login[BOUND_KEY] == JSON_BODY_LIMIT
