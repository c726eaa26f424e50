"""Jobs, models, recommendations, policy and applied settings over REST: shapes and bad input.

Jobs here run in-process through the same ``run_job`` a worker calls (the
engine itself is exercised with real workers in ``test_engine.py``).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from backend.training.reaper import reap_once
from backend.training.runner import run_job
from tests.backend.training.conftest import TINY
from tests.conftest import table_counts


def _upload(client, pid, task="vertical", pairs=((20, 25), (30, 35)), seconds=6.0, seed=0):
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    eps = simulate_episodes([task], list(pairs), episodes_per_pair=3, duration_s=seconds, seed=seed)
    r = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": (f"{task}-{seed}.csv", to_canonical_csv(eps), "text/csv")},
    )
    assert r.status_code == 201, r.text


@pytest.fixture
def trained(client, patient, database, settings):
    """A patient with one vertical model trained by the real runner."""
    _upload(client, patient["id"])
    r = client.post(
        f"/api/v1/patients/{patient['id']}/models", json={"scope": "vertical", "config": TINY}
    )
    assert r.status_code == 202, r.text
    [job] = r.json()["jobs"]
    assert run_job(database, settings, job["id"]) == "succeeded"
    return client.get(f"/api/v1/jobs/{job['id']}").json()


def _errors(r):
    return [(e["code"], e.get("column")) for e in r.json()["errors"]]


def test_a_finished_job_its_model_and_recommendation(client, patient, trained):
    assert (
        trained["status"] == "succeeded" and trained["progress"] == 1.0 and trained["attempts"] == 1
    )
    assert trained["metrics"]["series"][-1]["step"] == TINY["max_steps"]
    model = client.get(f"/api/v1/models/{trained['model_id']}").json()
    assert model["task"] == "vertical" and model["scope"] == "vertical" and model["stale"] is False
    assert model["reward"]["name"] == "clinical"  # new models' default (models.rewards)
    assert set(model["reward"]["params"]["weights"]) == {
        "effort_mean",
        "path_per_min",
        "unintended_motion",
        "effort_without_motion",
        "low_drive_motion",
    }
    assert model["config"]["hidden_width"] == TINY["hidden_width"]
    # the value of holding each recorded pair (fitted Q evaluation) is stored with the model
    held = model["evaluation"]["pair_values"]["vertical"]
    assert len(held) >= 2 and all(v["ci_low"] <= v["mean"] <= v["ci_high"] for v in held)
    assert trained["metrics"]["series"][-1]["fqe/td"] is not None
    assert model["dataset"]["n_episodes"] == 6 and model["versions"]["torch"].startswith("2.13")
    [rec] = client.get(f"/api/v1/patients/{patient['id']}/recommendations").json()["items"]
    assert rec["model_id"] == model["id"] and rec["task"] == "vertical"
    assert 20 <= rec["biceps_threshold"] <= 30 and 25 <= rec["triceps_threshold"] <= 35
    sup = rec["support"]
    recorded = {(20.0, 25.0), (30.0, 35.0)}
    assert tuple(sup["nearest_recorded"]) in recorded
    assert sup["never_recorded"] == (
        (rec["biceps_threshold"], rec["triceps_threshold"]) not in recorded
    )
    assert sup["episodes_there"] == (0 if sup["never_recorded"] else 3)
    # the model records what it recommended: the estimator's answer, the MQF's pair beside it
    stored = model["recommendation"]["vertical"]
    assert stored["estimator"] == "surrogate" and rec["estimator"] == "surrogate"
    assert (stored["biceps_threshold"], stored["triceps_threshold"]) == (
        rec["biceps_threshold"],
        rec["triceps_threshold"],
    )
    assert {"biceps_threshold", "triceps_threshold", "confidence"} <= set(stored["mqf"])
    # the guard's answer against the pair the card shows (models.guard.decide), with the model
    dyn = stored["dynamic"]
    assert dyn["model_id"] == model["id"] and dyn["offered"] is False and dyn["gain"] is None
    assert tuple(dyn["held_pair"]) == tuple(sup["nearest_recorded"])
    assert "too few episodes were recorded" in dyn["reason"]  # 3 a pair, 4 are needed
    assert {"n_effective", "episode_most_different", "schedule", "method"} <= set(dyn)
    assert stored["mqf"]["dynamic"]["offered"] is False  # the model's own, against its pair
    assert client.get(
        f"/api/v1/patients/{patient['id']}/recommendations", params={"task": "nope"}
    ).json() == {"items": []}
    listed = client.get(f"/api/v1/patients/{patient['id']}/jobs").json()
    assert listed["total"] == 1 and listed["items"][0]["model_id"] == model["id"]


def test_policy_answers_inside_the_trained_range(client, trained):
    states = [
        [a, b, t] for a in (10.0, 70.0, 130.0) for b in (0.0, 40.0, 90.0) for t in (0.0, 50.0)
    ]
    r = client.post(f"/api/v1/models/{trained['model_id']}/policy", json={"states": states})
    assert r.status_code == 200, r.text
    th = np.array(r.json()["thresholds"])
    assert th.shape == (len(states), 2)
    assert np.all((th[:, 0] >= 20) & (th[:, 0] <= 30)) and np.all(
        (th[:, 1] >= 25) & (th[:, 1] <= 35)
    )


@pytest.mark.parametrize(
    ("body", "column"),
    [
        ({"states": [[30, float("nan"), 10]]}, "states"),
        ({"states": [[30, 10]]}, "states.0.2"),
        ({"states": [[30, 10, 5, 1]]}, "states.0"),
        ({"states": [[30, 101, 5]]}, "states"),
        ({"states": []}, "states"),
        ({"states": [[30, 10, 10]] * 10_001}, "states"),
        ({"states": "no"}, "states"),
        ({"states": [[30, 10, 10]], "task": "horizontal"}, "task"),
    ],
)
def test_bad_policy_calls_are_422_naming_the_field(client, trained, body, column):
    import json

    r = client.post(
        f"/api/v1/models/{trained['model_id']}/policy",
        content=json.dumps(body).replace("NaN", "NaN"),
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422, r.text
    assert any(c == column or (c or "").startswith(column) for _, c in _errors(r)), _errors(r)


def test_training_requests_that_cannot_succeed_are_refused_with_the_reason(
    client, patient, database
):
    pid = patient["id"]
    r = client.post(f"/api/v1/patients/{pid}/models", json={"scope": "vertical"})
    assert r.status_code == 422 and _errors(r)[0][0] == "no_data"
    _upload(client, pid, pairs=((20, 25), (20, 35)))  # one biceps threshold only
    before = table_counts(database)
    r = client.post(f"/api/v1/patients/{pid}/models", json={"scope": "vertical"})
    assert r.status_code == 422 and _errors(r)[0][0] == "insufficient_thresholds"
    assert (
        "biceps" in r.json()["errors"][0]["message"]
        and "record" in r.json()["errors"][0]["message"]
    )
    for body, code, column in [
        ({"scope": "nope"}, "invalid_scope", "scope"),
        ({"scope": "combined"}, "invalid_scope", "scope"),  # one task only
        ({"scope": "vertical", "config": {"gama": 0.5}}, "invalid_config", "config.gama"),
        ({"scope": "vertical", "config": {"gamma": 1.5}}, "invalid_config", "config.gamma"),
        ({"scope": "vertical", "config": {"basis": "spline"}}, "invalid_config", "config.basis"),
        ({"scope": "vertical", "sessions": [999]}, "invalid", "sessions"),
        ({"scope": "vertical", "extra": 1}, "invalid", "extra"),
        ({}, "invalid", "scope"),
    ]:
        r = client.post(f"/api/v1/patients/{pid}/models", json=body)
        assert r.status_code == 422, (body, r.text)
        assert (code, column) in _errors(r), (body, _errors(r))
    assert table_counts(database) == before
    assert client.post("/api/v1/patients/999/models", json={"scope": "all"}).status_code == 404


def test_cancel_a_queued_job_and_the_reaper_leaves_it_alone(client, patient, database, settings):
    _upload(client, patient["id"])
    [job] = client.post(
        f"/api/v1/patients/{patient['id']}/models", json={"scope": "vertical", "config": TINY}
    ).json()["jobs"]
    r = client.post(f"/api/v1/jobs/{job['id']}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled" and r.json()["finished_at"]
    assert run_job(database, settings, job["id"]) == "skipped"  # a late delivery does nothing
    sent = []
    assert reap_once(database, settings, sent.append) == {"requeued": [], "failed": [], "sent": []}
    assert client.post(f"/api/v1/jobs/{job['id']}/cancel").status_code == 409
    assert client.get("/api/v1/jobs/999").status_code == 404


def test_a_failing_job_ends_failed_with_its_error(client, patient, database, settings):
    _upload(client, patient["id"])
    [job] = client.post(
        f"/api/v1/patients/{patient['id']}/models", json={"scope": "vertical", "config": TINY}
    ).json()["jobs"]
    # The data vanish between queueing and running: the worker must end the job, not hang.
    sessions = client.get(f"/api/v1/patients/{patient['id']}/sessions").json()["items"]
    for s in sessions:
        client.delete(f"/api/v1/sessions/{s['id']}")
    assert run_job(database, settings, job["id"]) == "failed"
    got = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert got["status"] == "failed" and "no episodes" in got["error"] and got["finished_at"]
    assert client.get(f"/api/v1/patients/{patient['id']}/models").json()["total"] == 0


def test_applied_settings_are_recorded_and_listed_newest_first(client, patient, trained):
    pid = patient["id"]
    r = client.post(
        f"/api/v1/patients/{pid}/applied",
        json={
            "task": "vertical",
            "biceps_threshold": 25,
            "triceps_threshold": 30,
            "source": "recommendation",
            "model_id": trained["model_id"],
        },
    )
    assert r.status_code == 201, r.text
    client.post(
        f"/api/v1/patients/{pid}/applied",
        json={
            "task": "vertical",
            "biceps_threshold": 35,
            "triceps_threshold": 30,
            "source": "manual",
        },
    )
    listed = client.get(f"/api/v1/patients/{pid}/applied").json()
    assert listed["total"] == 2 and listed["items"][0]["source"] == "manual"
    bad = client.post(
        f"/api/v1/patients/{pid}/applied",
        json={
            "task": "vertical",
            "biceps_threshold": 120,
            "triceps_threshold": 30,
            "source": "guess",
        },
    )
    assert bad.status_code == 422 and {"biceps_threshold", "source"} <= {c for _, c in _errors(bad)}


def test_applied_settings_name_who_applied_them(client, key_client, patient, database):
    """The answer keeps the actor id and carries its display name (the report's resolution)."""
    from backend.db import UserRow

    pid = patient["id"]
    body = {"task": "vertical", "biceps_threshold": 35, "triceps_threshold": 30, "source": "manual"}
    by_user = client.post(f"/api/v1/patients/{pid}/applied", json=body).json()
    with database.session() as s:
        admin_id = s.query(UserRow.id).filter(UserRow.username == "admin").scalar()
    assert by_user["applied_by"] == f"user:{admin_id}" and by_user["applied_by_name"] == "admin"
    tool = key_client(["patients:write", "recommendations:read"])
    by_key = tool.post(f"/api/v1/patients/{pid}/applied", json=body).json()
    assert by_key["applied_by"] == f"key:{tool.key_id}"
    assert by_key["applied_by_name"] == "API key test tool"
    with database.session() as s:  # the name is looked up when answering, not stored
        s.get(UserRow, admin_id).username = "admin-renamed"
    listed = tool.get(f"/api/v1/patients/{pid}/applied").json()["items"]
    assert [(a["applied_by"], a["applied_by_name"]) for a in listed] == [
        (f"key:{tool.key_id}", "API key test tool"),
        (f"user:{admin_id}", "admin-renamed"),
    ]


def test_a_model_download_loads_without_the_service(client, trained):
    from models.train import TrainedModel

    r = client.get(f"/api/v1/models/{trained['model_id']}/download")
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/octet-stream"
    name = f"exotune-model-{trained['model_id']}.bin"
    assert r.headers["content-disposition"] == (
        f"attachment; filename=\"{name}\"; filename*=UTF-8''{name}"
    )
    assert r.headers["x-content-sha256"] == hashlib.sha256(r.content).hexdigest()
    model = TrainedModel.from_bytes(r.content)
    assert model.manifest["task"] == "vertical"


def test_a_job_names_who_asked_for_it(client, anon_client, patient):
    """``requested_by`` is the actor id; ``requested_by_name`` what a person reads."""
    _upload(client, patient["id"])
    url = f"/api/v1/patients/{patient['id']}/models"
    r = client.post(url, json={"scope": "vertical", "config": TINY})
    assert r.status_code == 202, r.text
    by_admin = client.get(f"/api/v1/jobs/{r.json()['jobs'][0]['id']}").json()
    assert by_admin["requested_by"].startswith("user:")
    assert by_admin["requested_by_name"] == "admin"

    key = client.post(
        "/api/v1/api-keys", json={"name": "clinic tool", "scopes": ["models:write", "models:read"]}
    ).json()
    r = anon_client.post(
        url,
        json={"scope": "vertical", "config": TINY},
        headers={"Authorization": f"Bearer {key['key']}"},
    )
    assert r.status_code == 202, r.text
    listing = client.get(f"/api/v1/patients/{patient['id']}/jobs").json()["items"]
    names = {j["requested_by"]: j["requested_by_name"] for j in listing}
    assert names == {by_admin["requested_by"]: "admin", f"key:{key['id']}": "API key clinic tool"}


def test_a_job_whose_worker_is_lost_is_requeued_once_then_failed(
    client, patient, database, settings
):
    """The reaper's two answers to a running job with a stale heartbeat: re-queued on its
    first attempt (and sent again), failed with the reason on its last."""
    import datetime as dt

    from backend.db import JobRow, utcnow

    _upload(client, patient["id"])
    [job] = client.post(
        f"/api/v1/patients/{patient['id']}/models", json={"scope": "vertical", "config": TINY}
    ).json()["jobs"]
    stale = utcnow() - dt.timedelta(seconds=10 * settings.job_heartbeat_s)

    def running(attempts: int) -> None:
        with database.session() as s:
            row = s.get(JobRow, job["id"])
            row.status, row.attempts, row.heartbeat_at = "running", attempts, stale
            row.started_at, row.worker, row.enqueued_at = stale, "gone", stale
            s.commit()

    running(1)
    sent: list[int] = []
    assert reap_once(database, settings, sent.append) == {
        "requeued": [job["id"]],
        "failed": [],
        "sent": [job["id"]],
    }
    got = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert got["status"] == "queued" and "re-queued (attempt 2 of 2)" in got["error"]
    running(2)
    assert reap_once(database, settings, sent.append)["failed"] == [job["id"]]
    got = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert got["status"] == "failed" and "stopped responding" in got["error"]
    assert got["finished_at"]
    # settled: a second pass changes nothing
    assert reap_once(database, settings, sent.append) == {"requeued": [], "failed": [], "sent": []}
