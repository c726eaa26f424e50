"""The dynamic policy over REST with the device limits: dt_s, min_dwell_s, max_step."""

from __future__ import annotations

import json

import numpy as np
import pytest

from backend.training.runner import run_job
from models.policy import hold_thresholds
from tests.backend.training.conftest import TINY
from tests.backend.training.test_api_jobs import _upload


@pytest.fixture
def model_id(client, patient, database, settings):
    """A vertical model trained by the real runner on pairs (20, 25) and (30, 35)."""
    _upload(client, patient["id"])
    r = client.post(
        f"/api/v1/patients/{patient['id']}/models", json={"scope": "vertical", "config": TINY}
    )
    assert r.status_code == 202, r.text
    [job] = r.json()["jobs"]
    assert run_job(database, settings, job["id"]) == "succeeded"
    return client.get(f"/api/v1/jobs/{job['id']}").json()["model_id"]


def _states(n: int = 400, seed: int = 0) -> list[list[float]]:
    """A wandering sequence of states that makes the raw policy answer move."""
    rng = np.random.default_rng(seed)
    angle = np.clip(70 + 60 * np.sin(np.linspace(0, 12, n)), 0, 135)
    e_b = np.clip(50 + 50 * np.sin(np.linspace(0, 31, n)) + rng.normal(0, 5, n), 0, 100)
    e_t = np.clip(50 + 50 * np.cos(np.linspace(0, 23, n)) + rng.normal(0, 5, n), 0, 100)
    return np.stack([angle, e_b, e_t], axis=1).round(2).tolist()


def _changes(th: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.any(th[1:] != th[:-1], axis=1)) + 1


def _post(client, model_id, body):
    return client.post(f"/api/v1/models/{model_id}/policy", json=body)


def test_an_old_client_gets_the_held_pair_and_the_raw_answer_beside_it(client, model_id):
    states = _states()
    r = _post(client, model_id, {"states": states})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["limits"] == {"dt_s": 0.05, "min_dwell_s": 2.0, "max_step": 5.0}
    held, raw = np.array(body["thresholds"]), np.array(body["raw_thresholds"])
    assert held.shape == raw.shape == (len(states), 2)
    # the raw answer jumps by more than a step, at states closer together than the dwell
    raw_changes = _changes(raw)
    assert len(raw_changes) >= 5 and np.diff(raw_changes).min() < 40
    assert np.abs(np.diff(raw, axis=0)).max() > 5.0
    changes = _changes(held)
    assert body["changes"] == len(changes) >= 1
    assert np.all(np.diff(np.concatenate([[0], changes])) >= 40)  # 2 s at 0.05 s per state
    assert np.abs(np.diff(held, axis=0)).max() <= 5.0
    rng = body["trained_range"]
    assert np.all((held[:, 0] >= rng["biceps"][0]) & (held[:, 0] <= rng["biceps"][1]))
    assert np.all((held[:, 1] >= rng["triceps"][0]) & (held[:, 1] <= rng["triceps"][1]))
    np.testing.assert_array_equal(held, hold_thresholds(raw, trained_range=rng))


def test_no_dwell_and_no_step_limit_is_the_behaviour_before_the_limits(client, model_id):
    states = _states(seed=1)
    free = _post(client, model_id, {"states": states, "min_dwell_s": 0, "max_step": None})
    assert free.status_code == 200, free.text
    body = free.json()
    assert body["limits"] == {"dt_s": 0.05, "min_dwell_s": 0.0, "max_step": None}
    assert body["thresholds"] == body["raw_thresholds"]
    assert body["changes"] == len(_changes(np.array(body["raw_thresholds"])))
    default = _post(client, model_id, {"states": states}).json()
    assert default["raw_thresholds"] == body["raw_thresholds"]
    assert default["thresholds"] != body["thresholds"]


def test_dt_s_sets_the_clock_the_dwell_counts_on(client, model_id):
    states = _states(seed=2)
    r = _post(
        client, model_id, {"states": states, "dt_s": 0.5, "min_dwell_s": 1.0, "max_step": 2.5}
    )
    assert r.status_code == 200, r.text
    body = r.json()
    held, raw = np.array(body["thresholds"]), np.array(body["raw_thresholds"])
    assert np.all(np.diff(np.concatenate([[0], _changes(held)])) >= 2)  # 1 s at 0.5 s per state
    assert np.abs(np.diff(held, axis=0)).max() <= 2.5
    expected = hold_thresholds(
        raw, dt_s=0.5, min_dwell_s=1.0, max_step=2.5, trained_range=body["trained_range"]
    )
    np.testing.assert_array_equal(held, expected)
    # at 0.05 s per state the same dwell holds ten times as many states
    slow = _post(
        client, model_id, {"states": states, "dt_s": 0.05, "min_dwell_s": 1.0, "max_step": 2.5}
    ).json()
    assert slow["changes"] < body["changes"]


@pytest.mark.parametrize(
    ("extra", "column"),
    [
        ({"dt_s": 0}, "dt_s"),
        ({"dt_s": -0.05}, "dt_s"),
        ({"dt_s": 11}, "dt_s"),
        ({"dt_s": "fast"}, "dt_s"),
        ({"dt_s": float("inf")}, "dt_s"),
        ({"min_dwell_s": -1}, "min_dwell_s"),
        ({"min_dwell_s": 0.01}, "min_dwell_s"),  # shorter than dt_s 0.05
        ({"min_dwell_s": 0.4, "dt_s": 0.5}, "min_dwell_s"),
        ({"min_dwell_s": 4000}, "min_dwell_s"),
        ({"min_dwell_s": float("nan")}, "min_dwell_s"),
        ({"max_step": 0}, "max_step"),
        ({"max_step": -5}, "max_step"),
        ({"max_step": 101}, "max_step"),
        ({"max_step": float("nan")}, "max_step"),
        ({"dwell": 2}, "dwell"),
    ],
)
def test_bad_limits_are_422_naming_the_field(client, model_id, extra, column):
    body = {"states": [[30.0, 10.0, 10.0]], **extra}
    r = client.post(
        f"/api/v1/models/{model_id}/policy",
        content=json.dumps(body),  # NaN and Infinity as JSON's extensions
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422, r.text
    errors = r.json()["errors"]
    assert [e["column"] for e in errors] == [column], errors
    assert column in errors[0]["message"]
    if column == "min_dwell_s" and extra.get("min_dwell_s") in (0.01, 0.4):
        assert "dt_s" in errors[0]["message"] and "0 for no dwell" in errors[0]["message"]


def test_the_limits_are_documented_in_the_openapi_schema(client):
    schemas = client.get("/api/v1/openapi.json").json()["components"]["schemas"]
    req = schemas["PolicyRequest"]["properties"]
    assert req["dt_s"]["default"] == 0.05 and req["dt_s"]["exclusiveMinimum"] == 0
    assert req["min_dwell_s"]["default"] == 2.0 and req["min_dwell_s"]["minimum"] == 0
    assert req["max_step"]["default"] == 5.0
    for name in ("dt_s", "min_dwell_s", "max_step"):
        assert req[name]["description"]
    assert "null" in req["max_step"]["description"]
    out = schemas["PolicyOut"]["properties"]
    assert {"thresholds", "raw_thresholds", "changes", "limits", "trained_range"} <= set(out)
