"""``exotune users ...`` and ``exotune apikey ...`` against the configured database."""

from __future__ import annotations

import hashlib
import io

from backend.cli import main


def run(capsys, *argv: str, stdin: str | None = None, monkeypatch=None) -> tuple[int, str, str]:  # noqa: ANN001
    if stdin is not None:
        monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_users_commands(cli_env, capsys, monkeypatch):
    rc, out, _ = run(
        capsys,
        "users",
        "create",
        "Carla",
        "--role",
        "viewer",
        "--password-stdin",
        stdin="a-long-password\n",
        monkeypatch=monkeypatch,
    )
    assert rc == 0 and "carla" in out
    monkeypatch.setattr("sys.stdin", io.StringIO(""))  # not a terminal: generated, shown once
    rc, out, _ = run(capsys, "users", "create", "dan")
    assert rc == 0 and "password (shown once):" in out
    rc, out, _ = run(capsys, "users", "list")
    assert "carla" in out and "viewer" in out and "dan" in out and "clinician" in out
    rc, _, err = run(capsys, "users", "create", "dan")
    assert rc == 1 and "already exists" in err
    rc, out, _ = run(capsys, "users", "disable", "carla")
    assert rc == 0 and "disabled" in out
    rc, out, _ = run(capsys, "users", "list")
    assert "disabled" in out
    rc, out, _ = run(
        capsys,
        "users",
        "reset-password",
        "dan",
        "--password-stdin",
        stdin="short\n",
        monkeypatch=monkeypatch,
    )
    assert rc == 1
    rc, out, _ = run(
        capsys,
        "users",
        "reset-password",
        "dan",
        "--password-stdin",
        stdin="another-long-one\n",
        monkeypatch=monkeypatch,
    )
    assert rc == 0 and "changed" in out
    rc, _, err = run(capsys, "users", "disable", "nobody")
    assert rc == 1 and "no user" in err


def test_apikey_commands(cli_env, capsys):
    from backend.db import ApiKeyRow, Database

    rc, out, _ = run(
        capsys, "apikey", "create", "lab", "--scope", "patients:read", "--scope", "policy:read"
    )
    assert rc == 0
    secret = out.split("digest): ")[1].strip()
    assert secret.startswith("exk_")
    rc, out, _ = run(capsys, "apikey", "list")
    assert "lab" in out and secret not in out and "active" in out
    db = Database(cli_env.database_url)
    with db.session() as s:
        [key] = s.query(ApiKeyRow).all()
        assert key.secret_sha256 == hashlib.sha256(secret.encode()).hexdigest()
        assert key.scopes == ["patients:read", "policy:read"]
    db.dispose()
    rc, out, _ = run(capsys, "apikey", "revoke", "1")
    assert rc == 0 and "revoked" in out
    rc, _, err = run(capsys, "apikey", "revoke", "7")
    assert rc == 1 and "does not exist" in err
