"""The job engine end to end: real Celery workers on the embedded broker and on Redis, on
SQLite and PostgreSQL, and the faults the design names (killed worker, cancel, lost enqueue)."""

from __future__ import annotations

import datetime as dt
import os
import signal

import numpy as np
import pytest

from models.train import TrainedModel
from tests.backend.training.conftest import (
    ENDLESS,
    FEW_SECONDS,
    TINY,
    base_env,
    serve,
    spawn,
    wait_for,
)
from tests.conftest import REDIS_URL


def _check_trained_patient(api, pid: int, tasks: list[str]) -> None:
    recs = api.http.get(f"/patients/{pid}/recommendations").json()["items"]
    assert sorted(r["task"] for r in recs) == sorted(tasks)
    for r in recs:
        assert (
            20 <= r["biceps_threshold"] <= 30 and 25 <= r["triceps_threshold"] <= 35
        )  # the trained range
        assert 0 <= r["confidence"] <= 1 and r["stale"] is False
        assert r["evaluation"]["method"]
    models = api.http.get(f"/patients/{pid}/models").json()["items"]
    blob = api.http.get(f"/models/{models[0]['id']}/download").content
    loaded = TrainedModel.from_bytes(blob)
    states = [[40.0, 60.0, 10.0], [80.0, 5.0, 45.0]]
    got = api.http.post(f"/models/{models[0]['id']}/policy", json={"states": states}).json()
    raw = loaded.policy(np.array(states))
    assert np.allclose(got["raw_thresholds"], raw)
    # the device's pair: the first state sets it, the second (0.05 s later) is within the dwell
    assert np.allclose(got["thresholds"], [raw[0], raw[0]])


@pytest.mark.slow
def test_embedded_broker_trains_every_scope_through_the_api(tmp_path):
    with serve(tmp_path, EXOTUNE_WORKERS="1") as api:
        pid = api.patient("ENGINE-1")
        api.upload(pid, "vertical")
        api.upload(pid, "horizontal", seed=1)
        jobs = api.train(pid, "all", TINY)
        assert [j["scope"] for j in jobs] == ["horizontal", "vertical", "combined"]
        assert all(j["status"] == "queued" for j in jobs)
        done = [api.wait_status(j["id"], ("succeeded", "failed", "cancelled")) for j in jobs]
        assert [d["status"] for d in done] == ["succeeded"] * 3, [d["error"] for d in done]
        for d in done:
            assert d["progress"] == 1.0 and d["model_id"] and d["metrics"]["series"]
            assert d["started_at"] <= d["finished_at"]
        combined = api.http.get(f"/models/{done[2]['model_id']}").json()
        assert combined["task"] is None and combined["tasks"] == ["horizontal", "vertical"]
        _check_trained_patient(api, pid, ["horizontal", "vertical"])
        # new data makes the task's models stale
        api.upload(pid, "vertical", seed=2)
        models = {
            m["scope"]: m["stale"] for m in api.http.get(f"/patients/{pid}/models").json()["items"]
        }
        assert models == {"vertical": True, "combined": True, "horizontal": False}


@pytest.mark.redis
@pytest.mark.slow
def test_redis_broker_with_a_separate_worker(tmp_path, redis_queue):
    env = {
        "EXOTUNE_BROKER_URL": f"{REDIS_URL}/0",
        "EXOTUNE_QUEUE": redis_queue,
        "EXOTUNE_WORKERS": "0",
    }
    with (
        serve(tmp_path, **env) as api,
        spawn(["worker"], base_env(tmp_path / "data", **env), tmp_path / "worker.log"),
    ):
        pid = api.patient("ENGINE-REDIS")
        api.upload(pid)
        [j] = api.train(pid, "vertical", TINY)
        assert api.wait_status(j["id"], ("succeeded", "failed"))["status"] == "succeeded"
        _check_trained_patient(api, pid, ["vertical"])


@pytest.mark.postgres
@pytest.mark.redis
@pytest.mark.slow
def test_postgres_database_with_redis_workers(tmp_path, pg_url, redis_queue):
    env = {
        "EXOTUNE_DATABASE_URL": pg_url,
        "EXOTUNE_BROKER_URL": f"{REDIS_URL}/0",
        "EXOTUNE_QUEUE": redis_queue,
        "EXOTUNE_WORKERS": "1",
    }
    with serve(tmp_path, **env) as api:
        assert api.http.get("/health").json()["database"] == "postgresql"
        pid = api.patient("ENGINE-PG")
        api.upload(pid)
        [j] = api.train(pid, "vertical", TINY)
        assert api.wait_status(j["id"], ("succeeded", "failed"))["status"] == "succeeded"
        _check_trained_patient(api, pid, ["vertical"])


@pytest.mark.slow
def test_killed_worker_is_restarted_and_its_job_requeued_once(tmp_path):
    with serve(tmp_path, EXOTUNE_WORKERS="1") as api:
        pid = api.patient("ENGINE-KILL")
        api.upload(pid)
        [j] = api.train(pid, "vertical", FEW_SECONDS)
        running = wait_for(
            lambda: (lambda d: d if d["status"] == "running" and d["steps_done"] > 0 else None)(
                api.job(j["id"])
            ),
            what="the job to be training",
        )
        victim = int(running["worker"].rsplit(":", 1)[1])
        os.kill(victim, signal.SIGKILL)
        # the API keeps answering while the job is reaped and re-run by the restarted worker
        requeued = wait_for(
            lambda: (lambda d: d if d["attempts"] == 2 or d["status"] == "queued" else None)(
                api.job(j["id"])
            ),
            what="the reaper to re-queue the job",
        )
        assert requeued["status"] in ("queued", "running")
        assert api.http.get("/health").status_code == 200
        final = api.wait_status(j["id"], ("succeeded", "failed"))
        assert final["status"] == "succeeded", final["error"]
        assert final["attempts"] == 2
        assert int(final["worker"].rsplit(":", 1)[1]) != victim
        models = api.http.get(f"/patients/{pid}/models").json()
        assert models["total"] == 1 and models["items"][0]["job_id"] == j["id"]


@pytest.mark.slow
def test_cancel_stops_a_running_job_without_a_model(tmp_path):
    with serve(tmp_path, EXOTUNE_WORKERS="1") as api:
        pid = api.patient("ENGINE-CANCEL")
        api.upload(pid)
        [j] = api.train(pid, "vertical", ENDLESS)
        wait_for(lambda: api.job(j["id"])["steps_done"] > 0, what="the job to be training")
        r = api.http.post(f"/jobs/{j['id']}/cancel")
        assert r.status_code == 200 and r.json()["cancel_requested"] is True
        final = api.wait_status(j["id"], ("cancelled", "succeeded", "failed"), timeout=60)
        assert final["status"] == "cancelled" and final["model_id"] is None
        assert 0 < final["steps_done"] < ENDLESS["max_steps"]
        assert api.http.get(f"/patients/{pid}/models").json()["total"] == 0
        assert api.http.post(f"/jobs/{j['id']}/cancel").status_code == 409


@pytest.mark.slow
def test_two_patients_train_at_the_same_time(tmp_path):
    with serve(tmp_path, EXOTUNE_WORKERS="2") as api:
        jobs = []
        for code in ("ENGINE-A", "ENGINE-B"):
            pid = api.patient(code)
            api.upload(pid)
            jobs += api.train(pid, "vertical", FEW_SECONDS)
        a, b = (api.wait_status(j["id"], ("succeeded", "failed")) for j in jobs)
        assert a["status"] == b["status"] == "succeeded"
        start_a, end_a = (
            dt.datetime.fromisoformat(a["started_at"]),
            dt.datetime.fromisoformat(a["finished_at"]),
        )
        start_b, end_b = (
            dt.datetime.fromisoformat(b["started_at"]),
            dt.datetime.fromisoformat(b["finished_at"]),
        )
        assert start_a < end_b and start_b < end_a, "the two jobs did not overlap"
        assert a["worker"] != b["worker"]


@pytest.mark.slow
def test_a_failed_enqueue_leaves_the_job_queued_and_the_reaper_sends_it(tmp_path):
    # The API's broker is unreachable (nothing listens on port 1): the enqueue fails.
    with serve(tmp_path, EXOTUNE_WORKERS="0", EXOTUNE_BROKER_URL="redis://127.0.0.1:1/0") as api:
        pid = api.patient("ENGINE-LOST")
        api.upload(pid)
        [j] = api.train(pid, "vertical", TINY)
        queued = api.job(j["id"])
        assert queued["status"] == "queued" and queued["started_at"] is None
        # A worker on a working broker: its reaper finds the unsent job and sends it.
        with spawn(["worker"], base_env(tmp_path / "data"), tmp_path / "worker.log"):
            final = api.wait_status(j["id"], ("succeeded", "failed"))
        assert final["status"] == "succeeded", final["error"]
        assert final["attempts"] == 1


@pytest.mark.slow
def test_a_real_worker_takes_queued_jobs_round_robin_by_requester(tmp_path):
    import httpx

    from backend.auth.scopes import KEY_SCOPES

    # no worker while the jobs are queued: the admin's three, then an API key's one
    with serve(tmp_path, EXOTUNE_WORKERS="0") as api:
        pid = api.patient("ENGINE-FAIR")
        api.upload(pid)
        mine = [api.train(pid, "vertical", TINY)[0]["id"] for _ in range(3)]
        key = api.http.post("/api-keys", json={"name": "fair", "scopes": list(KEY_SCOPES)})
        assert key.status_code == 201, key.text
        with httpx.Client(
            base_url=api.base + "/api/v1", headers={"X-API-Key": key.json()["key"]}, timeout=60
        ) as other:
            r = other.post(f"/patients/{pid}/models", json={"scope": "vertical", "config": TINY})
            assert r.status_code == 202, r.text
            [theirs] = [j["id"] for j in r.json()["jobs"]]
        # one worker runs them one at a time: the key's job second, not last
        with spawn(["worker"], base_env(tmp_path / "data"), tmp_path / "worker.log"):
            done = [api.wait_status(j, ("succeeded", "failed")) for j in (*mine, theirs)]
    assert all(d["status"] == "succeeded" for d in done), [d["error"] for d in done]
    started = sorted(done, key=lambda d: d["started_at"])
    assert [d["id"] for d in started] == [mine[0], theirs, mine[1], mine[2]]
