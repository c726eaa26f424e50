"""A small simulated patient with a trained model, for the report and FHIR tests.

Two tasks recorded on a 3 x 3 grid (3 episodes per pair, 8 s each), a model trained
for ``vertical`` only with the tiny config (a few seconds, the real trainer, run in
this process), and one applied setting at a pair that was never recorded.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from backend.ingest.writers import to_canonical_csv
from models.simulator import simulate_episodes

GRID = [(b, t) for b in (20, 30, 40) for t in (20, 30, 40)]
FILE_NAME = "jane-doe-2026-03-01-vertical.csv"
PATIENT_NOTES = "Jane Doe, born 1961, lives at 12 Elm Street"
SESSION_NOTES = "Session notes: Jane was tired today"
APPLIED_NOTES = "Set by Dr. Example after talking to Jane"
APPLIED = (35.0, 25.0)  # never recorded: the nearest recorded pair stands in


@dataclass
class Trained:
    patient_id: int
    code: str
    model_id: int
    recommendation: dict


def upload(client, pid: int, task: str, seed: int, name: str, **fields) -> dict:  # noqa: ANN001
    eps = simulate_episodes([task], GRID, episodes_per_pair=3, duration_s=8.0, seed=seed)
    r = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": (name, to_canonical_csv(eps), "text/csv")},
        data={"task": task, **fields},
    )
    assert r.status_code == 201, r.text
    return r.json()


def make_trained(client, database, settings, code: str = "P-REPORT") -> Trained:  # noqa: ANN001
    from backend.training import runner
    from tests.backend.training.conftest import TINY

    r = client.post("/api/v1/patients", json={"code": code, "notes": PATIENT_NOTES})
    assert r.status_code == 201, r.text
    pid = r.json()["id"]
    upload(
        client,
        pid,
        "vertical",
        1,
        FILE_NAME,
        recorded_at="2026-03-01",
        device_side="left",
        notes=SESSION_NOTES,
    )
    upload(client, pid, "horizontal", 2, "jane-doe-horizontal.csv", recorded_at="2026-03-02")
    r = client.post(f"/api/v1/patients/{pid}/models", json={"scope": "vertical", "config": TINY})
    assert r.status_code == 202, r.text
    (job,) = r.json()["jobs"]
    assert runner.run_job(database, settings, job["id"]) == "succeeded"
    r = client.post(
        f"/api/v1/patients/{pid}/applied",
        json={
            "task": "vertical",
            "biceps_threshold": APPLIED[0],
            "triceps_threshold": APPLIED[1],
            "source": "manual",
            "notes": APPLIED_NOTES,
        },
    )
    assert r.status_code == 201, r.text
    (rec,) = client.get(
        f"/api/v1/patients/{pid}/recommendations", params={"task": "vertical"}
    ).json()["items"]
    return Trained(pid, code, rec["model_id"], rec)


@dataclass
class World:
    client: object  # TestClient signed in as admin
    database: object
    app: object
    trained: Trained

    def key_client(self, scopes: list[str]):  # noqa: ANN201
        from fastapi.testclient import TestClient

        from backend.auth import service

        with self.database.session() as s:
            secret, _ = service.create_key("report test tool", scopes, db=s)
        c = TestClient(self.app, raise_server_exceptions=False)
        c.headers["X-API-Key"] = secret
        return c


def world_fixture(migrated_template, tmp_path_factory) -> Iterator[World]:  # noqa: ANN001
    """One migrated database with the trained patient, shared by a module's read-only tests."""
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.db import Database
    from backend.settings import Settings, get_settings
    from tests.conftest import session_headers

    with pytest.MonkeyPatch.context() as mp:
        for key in list(os.environ):
            if key.startswith("EXOTUNE_"):
                mp.delenv(key)
        get_settings.cache_clear()
        settings = Settings(
            data_dir=tmp_path_factory.mktemp("report") / "data", env="test", _env_file=None
        )
        settings.ensure_data_dir()
        shutil.copyfile(migrated_template, settings.data_dir / "exotune.db")
        db = Database(settings.database_url)
        app = create_app(settings, db)
        try:
            with TestClient(app, raise_server_exceptions=False) as c:
                c.headers.update(session_headers(db))
                yield World(c, db, app, make_trained(c, db, settings))
        finally:
            db.dispose()
