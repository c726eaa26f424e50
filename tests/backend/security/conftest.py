"""Helpers for the security tests: a patient with a stored session, audit rows."""

from __future__ import annotations

import pytest

from tests.conftest import SAMPLES


def upload(client, patient_id: int, name: str = "c.csv", task: str = "vertical"):  # noqa: ANN001, ANN201
    return client.post(
        f"/api/v1/patients/{patient_id}/sessions",
        files={"file": (name, (SAMPLES / "canonical-example.csv").read_bytes())},
        data={"task": task},
    )


@pytest.fixture
def stored(client, patient) -> dict:
    """The fixture patient (created by admin) with one uploaded session."""
    r = upload(client, patient["id"])
    assert r.status_code == 201, r.text
    s = r.json()
    return {"patient": patient, "session": s, "episode": s["episodes"][0]}


def audit_rows(database, after_id: int = 0) -> list:  # noqa: ANN001
    from sqlalchemy import select

    from backend.db import AuditRow

    with database.session() as s:
        return list(s.scalars(select(AuditRow).where(AuditRow.id > after_id).order_by(AuditRow.id)))


def last_audit_id(database) -> int:  # noqa: ANN001
    rows = audit_rows(database)
    return rows[-1].id if rows else 0
