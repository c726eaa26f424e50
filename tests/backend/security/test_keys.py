"""API keys: shown once, stored as a digest, listed without the secret, revoked at once."""

from __future__ import annotations

import hashlib

from sqlalchemy import select

from backend.auth.scopes import KEY_SCOPES
from backend.db import ApiKeyRow


def test_create_list_use_and_revoke_a_key(client, anon_client, database, stored):
    r = client.post("/api/v1/api-keys", json={"name": "lab tool", "scopes": ["sessions:read"]})
    assert r.status_code == 201, r.text
    created = r.json()
    secret = created["key"]
    assert secret.startswith("exk_") and len(secret) >= 40
    assert created["scopes"] == ["sessions:read"] and created["revoked_at"] is None
    assert secret.startswith(created["prefix"]) and len(created["prefix"]) < 16

    with database.session() as s:
        row = s.get(ApiKeyRow, created["id"])
        stored_values = [str(v) for v in vars(row).values()]
    assert row.secret_sha256 == hashlib.sha256(secret.encode()).hexdigest()
    assert secret not in stored_values and row.secret_sha256 != secret

    listing = client.get("/api/v1/api-keys")
    assert listing.status_code == 200
    assert secret not in listing.text and row.secret_sha256 not in listing.text
    [item] = listing.json()["items"]
    assert "key" not in item and item["name"] == "lab tool"

    sid = stored["session"]["id"]
    for headers in ({"X-API-Key": secret}, {"Authorization": f"Bearer {secret}"}):
        assert anon_client.get(f"/api/v1/sessions/{sid}", headers=headers).status_code == 200
        assert anon_client.get("/api/v1/patients", headers=headers).status_code == 403
    me = anon_client.get("/api/v1/auth/me", headers={"X-API-Key": secret}).json()
    assert me == {
        "kind": "key",
        "id": created["id"],
        "name": "lab tool",
        "role": None,
        "scopes": ["sessions:read"],
        "expires_at": None,
        "csrf_token": None,
    }

    assert client.delete(f"/api/v1/api-keys/{created['id']}").status_code == 204
    r = anon_client.get(f"/api/v1/sessions/{sid}", headers={"X-API-Key": secret})
    assert r.status_code == 401 and "revoked" in r.json()["errors"][0]["message"]
    assert client.get("/api/v1/api-keys").json()["items"][0]["revoked_at"] is not None
    assert client.delete(f"/api/v1/api-keys/{created['id']}").status_code == 204  # idempotent
    assert client.delete("/api/v1/api-keys/999999").status_code == 404


def test_a_key_marks_its_last_use(key_client, database):
    c = key_client(["patients:read"])
    with database.session() as s:
        assert s.get(ApiKeyRow, c.key_id).last_used_at is None
    assert c.get("/api/v1/patients").status_code == 200
    with database.session() as s:
        assert s.get(ApiKeyRow, c.key_id).last_used_at is not None


def test_keys_need_known_scopes_and_a_name(client):
    assert client.post("/api/v1/api-keys", json={"name": "x", "scopes": []}).status_code == 422
    assert (
        client.post("/api/v1/api-keys", json={"name": "x", "scopes": ["root"]}).status_code == 422
    )
    assert (
        client.post("/api/v1/api-keys", json={"name": "", "scopes": ["policy:read"]}).status_code
        == 422
    )
    assert (
        client.post("/api/v1/api-keys", json={"name": "  ", "scopes": ["policy:read"]}).status_code
        == 422
    )


def test_a_key_cannot_manage_keys_or_users(key_client):
    c = key_client(list(KEY_SCOPES))
    assert (
        c.post("/api/v1/api-keys", json={"name": "x", "scopes": ["patients:read"]}).status_code
        == 403
    )
    assert c.get("/api/v1/users").status_code == 403
    assert c.get("/api/v1/audit").status_code == 200  # audit:read is a key scope (log collectors)


def test_digests_are_not_reversible_lookups(database):
    """Two keys never share a digest; the digest is of the whole secret."""
    from backend.auth import service

    with database.session() as s:
        a, ka = service.create_key("a", ["policy:read"], db=s)
        b, kb = service.create_key("b", ["policy:read"], db=s)
        assert a != b and ka.secret_sha256 != kb.secret_sha256
        assert s.scalar(select(ApiKeyRow).where(ApiKeyRow.secret_sha256 == a)) is None
