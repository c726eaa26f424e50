"""The guard's verdict in the product (issue 26): the recommendations answer's ``dynamic``
per task, from the newest model trained for it, and the policy endpoint marked offered or
not, with the change the guard valued along the states."""

from __future__ import annotations

import numpy as np

from backend.training.runner import run_job
from models.policy import hold_thresholds
from tests.backend.training.conftest import TINY

#: a 3 x 3 block of the paper grid (as tests/models/test_guard.py)
#: small and fast, but enough steps for the check against the recordings (models.train)
SMALL = {**TINY, "max_steps": 600, "eval_interval": 200}
BLOCK = [(b, t) for b in (20.0, 25.0, 30.0) for t in (20.0, 25.0, 30.0)]


def _upload(client, pid, task, profile, episodes, seed=1):
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    eps = simulate_episodes(
        task, BLOCK, profile=profile, episodes_per_pair=episodes, duration_s=40.0, seed=seed
    )
    r = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": (f"{task}-{seed}.csv", to_canonical_csv(eps), "text/csv")},
    )
    assert r.status_code == 201, r.text


def _train(client, database, settings, pid, task):
    r = client.post(f"/api/v1/patients/{pid}/models", json={"scope": task, "config": SMALL})
    assert r.status_code == 202, r.text
    [job] = r.json()["jobs"]
    assert run_job(database, settings, job["id"]) == "succeeded"
    return client.get(f"/api/v1/jobs/{job['id']}").json()["model_id"]


def test_no_model_no_verdict_then_the_newest_models_verdict(client, patient, database, settings):
    pid = patient["id"]
    _upload(client, pid, "horizontal", "rising-spasticity", 4)
    [rec] = client.get(f"/api/v1/patients/{pid}/recommendations").json()["items"]
    assert rec["dynamic"] is None  # no model trained for the task yet
    model_id = _train(client, database, settings, pid, "horizontal")
    stored = client.get(f"/api/v1/models/{model_id}").json()["recommendation"]["horizontal"]
    [rec] = client.get(f"/api/v1/patients/{pid}/recommendations").json()["items"]
    dyn = rec["dynamic"]
    want = stored["dynamic"]
    assert dyn["model_id"] == model_id == want["model_id"]
    assert (dyn["offered"], dyn["gain"], dyn["objective_gain"], dyn["reason"]) == (
        want["offered"],
        want["gain"],
        want["objective_gain"],
        want["reason"],
    )
    assert dyn["held_pair"] == want["held_pair"] and dyn["schedule"] == want["schedule"]
    if want["gain"] is not None:
        g, og = dyn["gain"], dyn["objective_gain"]  # the clinical reward and the card's score
        assert g["ci_low"] <= g["mean"] <= g["ci_high"]
        assert og["ci_low"] <= og["mean"] <= og["ci_high"]
        assert dyn["offered"] == (g["ci_low"] > 0 and og["ci_low"] > 0)
    # the episode where the change differs most: an episode of this patient, by its id
    episode = dyn["episode_most_different"]
    if want["episode_most_different_is"] == "id":
        r = client.get(f"/api/v1/episodes/{episode}/samples")
        assert r.status_code == 200, r.text
    else:
        assert episode is None

    # a newer model answers for the task
    _upload(client, pid, "horizontal", "rising-spasticity", 4, seed=2)
    newer = _train(client, database, settings, pid, "horizontal")
    [rec] = client.get(f"/api/v1/patients/{pid}/recommendations").json()["items"]
    assert newer > model_id and rec["dynamic"]["model_id"] == newer


def test_the_policy_answers_for_research_marked_with_the_verdict(
    client, patient, database, settings
):
    pid = patient["id"]
    _upload(client, pid, "horizontal", "rising-spasticity", 6)
    model_id = _train(client, database, settings, pid, "horizontal")
    [rec] = client.get(f"/api/v1/patients/{pid}/recommendations").json()["items"]
    dyn = rec["dynamic"]
    assert dyn["schedule"], dyn["reason"]  # 6 episodes a pair: a change was valued
    n, dt = 30 * 20, 0.05  # 30 s of states
    states = [[70.0, 20.0, 20.0]] * n
    r = client.post(f"/api/v1/models/{model_id}/policy", json={"states": states, "dt_s": dt})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["offered"] is dyn["offered"] and body["dynamic"] == dyn
    assert len(body["thresholds"]) == n  # answered whether offered or not
    got = np.array(body["schedule_thresholds"])
    # the schedule's pair from each of its times, held by the device's limits
    t = np.arange(n) * dt
    raw = np.array(
        [[s["pair"] for s in dyn["schedule"] if s["from_s"] <= x][-1] for x in t], dtype=float
    )
    want = hold_thresholds(raw, dt_s=dt, min_dwell_s=2.0, max_step=5.0, trained_range=None)
    assert np.array_equal(got, want)
    start, end = dyn["schedule"][0]["pair"], dyn["schedule"][-1]["pair"]
    assert list(got[0]) == start and list(got[-1]) == end
