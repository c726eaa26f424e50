"""Bounded, fair, healthy training jobs (ADR 0017): the settings' caps over REST and in the
CLI help, the per-requester job limit (429), round-robin claims on SQLite and PostgreSQL,
a deleted patient's running job, and a diverged run failing with its reason.

Jobs run in-process through the runner a worker calls; nothing is mocked.
"""

from __future__ import annotations

import logging
import threading

import pytest
from sqlalchemy import func, select

from backend.db import Database, JobRow, ModelRow, PatientRow
from backend.training import runner
from backend.training.runner import claim_next, run_job
from models.config import WORK_MAX
from tests.backend.training.conftest import ENDLESS, TINY, wait_for
from tests.backend.training.test_api_jobs import _upload
from tests.conftest import table_counts

#: A probe's settings that each got a 202 before the caps (one run: ~48 h of the worker).
PROBE = {
    "max_steps": 10_000_000,
    "hidden_width": 4096,
    "hidden_layers": 8,
    "replicates": 64,
    "batch_size": 1_000_000,
    "torch_threads": 256,
}
#: Diverges within ~100 steps here (the TD loss grows ~10x per logged value): no target
#: smoothing (tau=1), the largest learning rate, a horizon of 1,000 steps, unbounded units.
DIVERGING = {
    **TINY,
    "max_steps": 1000,
    "min_steps": 1000,
    "lr": 1.0,
    "tau": 1.0,
    "gamma": 0.999,
    "activation": "relu",
}


def _train(client, pid, config, scope="vertical"):
    return client.post(f"/api/v1/patients/{pid}/models", json={"scope": scope, "config": config})


# --- caps ------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", sorted(PROBE))
def test_a_setting_past_its_cap_is_422_naming_it_and_the_cap(client, patient, database, key):
    before = table_counts(database)
    r = _train(client, patient["id"], {key: PROBE[key]})
    assert r.status_code == 422, r.text
    [err] = r.json()["errors"]
    schema = client.get("/api/v1/openapi.json").json()
    cap = schema["components"]["schemas"]["TrainRequest"]["properties"]["config"]["properties"][
        key
    ]["maximum"]
    assert err["column"] == f"config.{key}" and f"at most {int(cap):,}" in err["message"]
    assert table_counts(database) == before  # no job row


def test_too_much_work_altogether_is_422_on_max_steps(client, patient, database):
    before = table_counts(database)
    r = _train(
        client,
        patient["id"],
        {"hidden_width": 512, "hidden_layers": 6, "batch_size": 1024, "replicates": 10},
    )
    assert r.status_code == 422, r.text
    [err] = r.json()["errors"]
    assert err["column"] == "config.max_steps" and "estimated work" in err["message"]
    assert table_counts(database) == before


def test_openapi_states_the_bounds_and_the_429(client):
    schema = client.get("/api/v1/openapi.json").json()
    props = schema["components"]["schemas"]["TrainRequest"]["properties"]["config"]["properties"]
    assert (props["max_steps"]["minimum"], props["max_steps"]["maximum"]) == (1, 40_000)
    assert props["lr"]["exclusiveMinimum"] == 0 and props["lr"]["maximum"] == 1
    answers = schema["paths"]["/api/v1/patients/{patient_id}/models"]["post"]["responses"]
    assert "Retry-After" in answers["429"]["headers"]


def test_train_help_lists_each_settings_bounds(capsys):
    from backend.cli import main

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "max_steps (3000; an integer in [1, 40,000])" in out
    assert "hidden_width (64; an integer in [1, 512])" in out
    assert "torch_threads (1; an integer in [1, 2])" in out
    assert f"at most {WORK_MAX:.3g}" in out


def test_train_refuses_a_setting_past_its_cap_naming_it(cli_env, capsys):
    from backend.cli import main

    assert main(["train", "P-NONE", "--set", "max_steps=10000000"]) == 1
    err = capsys.readouterr().err
    assert "max_steps: must be at most 40,000" in err and "10000000" in err


# --- the per-requester limit -----------------------------------------------------------------


@pytest.fixture
def limit_two(settings):
    settings.jobs_per_requester = 2
    return settings


def test_past_the_job_limit_a_requester_gets_429_and_others_do_not(
    limit_two, client, patient, database
):
    from backend.training import service

    _upload(client, patient["id"])
    for _ in range(2):
        assert _train(client, patient["id"], TINY).status_code == 202
    before = table_counts(database)
    r = _train(client, patient["id"], TINY)
    assert r.status_code == 429, r.text
    assert r.headers["Retry-After"] == str(service.RETRY_AFTER_S)
    [err] = r.json()["errors"]
    assert err["code"] == "too_many_jobs" and "at most 2 training jobs" in err["message"]
    assert "you have 2" in err["message"]
    assert table_counts(database) == before  # nothing queued
    # another requester is not held by this one's jobs
    with database.session() as s:
        p = s.get(PatientRow, patient["id"])
        assert len(service.create_jobs(p, "vertical", TINY, db=s, requested_by="key:9", limit=2))
    # a finished (here: cancelled) job frees its place
    first = client.get(f"/api/v1/patients/{patient['id']}/jobs").json()["items"][-1]
    assert client.post(f"/api/v1/jobs/{first['id']}/cancel").status_code == 200
    assert _train(client, patient["id"], TINY).status_code == 202


# --- fair claims -----------------------------------------------------------------------------


def _claims_in_round_robin(db: Database) -> None:
    with db.session() as s:
        p = PatientRow(code="FAIR")
        s.add(p)
        s.flush()
        # A asks for three jobs, then B for one, then C's is cancelled before it runs
        for who in ("user:A", "user:A", "user:A", "user:B", "user:C"):
            s.add(JobRow(patient_id=p.id, scope="vertical", task="vertical", requested_by=who))
        s.flush()
        ids = list(s.scalars(select(JobRow.id).order_by(JobRow.id)))
        s.get(JobRow, ids[4]).cancel_requested = True
    a1, a2, a3, b1, _c1 = ids
    # one worker: A's first, then B's (A has one running), then A's others
    order = [claim_next(db) for _ in range(4)]
    assert order == [a1, b1, a2, a3]
    assert claim_next(db) is None  # the cancelled job is never claimed
    with db.session() as s:
        assert s.scalar(select(func.count()).where(JobRow.status == "running")) == 4


def test_claims_are_round_robin_by_requester_on_sqlite(database):
    _claims_in_round_robin(database)


def test_claims_are_round_robin_by_requester_on_postgres(pg_url):
    from backend import migrate

    migrate.upgrade(pg_url)
    db = Database(pg_url)
    try:
        _claims_in_round_robin(db)
    finally:
        db.dispose()


def test_a_requester_with_a_running_job_waits_for_one_without(database):
    with database.session() as s:
        p = PatientRow(code="FAIR-2")
        s.add(p)
        s.flush()
        for who in ("user:A", "user:A", "user:B"):
            s.add(JobRow(patient_id=p.id, scope="vertical", task="vertical", requested_by=who))
    first = claim_next(database)  # A's first runs (on one worker)
    # two workers: the second takes B's, not A's second, although A asked first
    second = claim_next(database)
    with database.session() as s:
        assert s.get(JobRow, first).requested_by == "user:A"
        assert s.get(JobRow, second).requested_by == "user:B"


# --- a deleted patient's running job -----------------------------------------------------------


def test_deleting_a_patient_cancels_its_running_job_without_a_model(
    client, patient, database, settings, caplog
):
    _upload(client, patient["id"])
    [job] = _train(client, patient["id"], ENDLESS).json()["jobs"]
    [queued] = _train(client, patient["id"], TINY).json()["jobs"]
    result: list[str] = []
    worker = threading.Thread(
        target=lambda: result.append(run_job(database, settings, job["id"])), daemon=True
    )
    caplog.set_level(logging.INFO, logger="exotune.jobs")
    worker.start()
    wait_for(
        lambda: client.get(f"/api/v1/jobs/{job['id']}").json()["steps_done"] > 0,
        what="the job to be training",
    )
    assert client.delete(f"/api/v1/patients/{patient['id']}").status_code == 204
    worker.join(120)
    assert not worker.is_alive(), "the job trained on after its patient was deleted"
    assert result == ["cancelled"]
    assert f"job {job['id']} cancelled: patient deleted" in caplog.text
    assert "AssertionError" not in caplog.text and "failed" not in caplog.text
    with database.session() as s:
        assert s.scalar(select(func.count()).select_from(ModelRow)) == 0
        assert s.scalar(select(func.count()).select_from(JobRow)) == 0
    # the queued job's message finds nothing to run
    assert run_job(database, settings, queued["id"]) == "skipped"
    assert runner.run_next(database, settings, queued["id"]) == "skipped"


def test_a_job_whose_patient_went_between_claim_and_start_ends_cancelled(
    client, patient, database, settings
):
    _upload(client, patient["id"])
    [job] = _train(client, patient["id"], TINY).json()["jobs"]
    assert runner.claim(database, job["id"])
    assert client.delete(f"/api/v1/patients/{patient['id']}").status_code == 204
    assert runner._run_claimed(database, settings, job["id"]) == "cancelled"
    with database.session() as s:
        assert s.scalar(select(func.count()).select_from(ModelRow)) == 0


# --- training health -------------------------------------------------------------------------


def test_a_diverging_run_fails_with_its_reason_and_leaves_no_model(
    client, patient, database, settings
):
    _upload(client, patient["id"])
    [job] = _train(client, patient["id"], DIVERGING).json()["jobs"]
    assert run_job(database, settings, job["id"]) == "failed"
    out = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert out["status"] == "failed" and out["model_id"] is None
    assert out["error"].startswith("training diverged: the loss rose from ")
    assert "1000x its early level" in out["error"]
    assert 0 < out["steps_done"] < DIVERGING["max_steps"]
    assert out["metrics"]["series"][-1]["step"] == out["steps_done"]  # the curve shows the rise
    assert client.get(f"/api/v1/patients/{patient['id']}/models").json()["total"] == 0
    [rec] = client.get(f"/api/v1/patients/{patient['id']}/recommendations").json()["items"]
    assert rec["model_id"] is None  # nothing is shown as the newest model
    # the same data with the default learning rate trains to a model
    [ok] = _train(client, patient["id"], TINY).json()["jobs"]
    assert run_job(database, settings, ok["id"]) == "succeeded"
