"""GET .../traces: selected pairs, binned answers for small panels, answers kept per data."""

from __future__ import annotations

import numpy as np
import pytest

from backend.demo import write_format
from models.simulator import simulate_episodes

PAIRS = [(20.0, 20.0), (20.0, 40.0), (40.0, 20.0)]


def _upload(client, pid, seed, pairs=PAIRS, task="vertical"):
    eps = simulate_episodes(task, pairs, episodes_per_pair=2, duration_s=8.0, seed=seed)
    r = client.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": (f"sim-{seed}.csv", write_format(eps, "canonical"), "text/csv")},
        data={"task": task},
    )
    assert r.status_code == 201, r.text


def _traces(client, pid, **params):
    r = client.get(f"/api/v1/patients/{pid}/traces", params={"task": "vertical", **params})
    assert r.status_code == 200, r.text
    return r.json()


def test_selected_pairs_only_and_binned_to_the_points_asked(client, patient):
    pid = patient["id"]
    _upload(client, pid, seed=1)
    full = _traces(client, pid, pairs="20-40,40-20")
    assert [(p["biceps_threshold"], p["triceps_threshold"]) for p in full["pairs"]] == [
        (20, 40),
        (40, 20),
    ]
    small = _traces(client, pid, pairs="20-40,40-20", points=16)
    for f, s in zip(full["pairs"], small["pairs"], strict=True):
        assert s["steps"] == f["steps"] == len(f["step"]) > 16
        assert len(s["step"]) == 16
        assert s["episodes"] == f["episodes"] == 2
        # the first bin's mean is the mean of the full means over its steps
        width = f["steps"] // 16
        assert s["angle"]["mean"][0] == pytest.approx(np.mean(f["angle"]["mean"][:width]), abs=2e-3)
        assert s["angle"]["lo"][0] == pytest.approx(min(f["angle"]["lo"][:width]), abs=1e-9)
    # more points than steps: the full answer
    assert _traces(client, pid, pairs="20-40", points=10_000)["pairs"][0] == full["pairs"][0]


def test_a_repeated_request_is_answered_alike_and_new_data_is_seen(client, patient):
    pid = patient["id"]
    _upload(client, pid, seed=2)
    first = _traces(client, pid, pairs="20-20", points=50)
    assert _traces(client, pid, pairs="20-20", points=50) == first
    _upload(client, pid, seed=3, pairs=[(20.0, 20.0)])
    after = _traces(client, pid, pairs="20-20", points=50)
    assert first["pairs"][0]["episodes"] == 2 and after["pairs"][0]["episodes"] == 4
    assert after["pairs"][0]["angle"]["mean"] != first["pairs"][0]["angle"]["mean"]
    # no episodes selected in either task: each answer names its own task
    _upload(client, pid, seed=6, pairs=[(30.0, 30.0)], task="horizontal")
    for task in ("vertical", "horizontal", "vertical"):
        none = _traces(client, pid, task=task, pairs="45-45", points=50)
        assert none == {"task": task, "align": "step", "pairs": []}


@pytest.mark.parametrize("points", ["1", "0", "many", "100001"])
def test_points_out_of_range_is_refused_by_name(client, patient, points):
    r = client.get(
        f"/api/v1/patients/{patient['id']}/traces", params={"task": "vertical", "points": points}
    )
    assert r.status_code == 422
    assert "points" in r.text


def test_a_repeated_summary_is_answered_alike_and_refreshed_outcomes_are_seen(
    client, patient, database
):
    """The summary kept per data: new episodes, and stored outcome metrics that changed."""
    from sqlalchemy import update

    from backend.db import OutcomeRow

    pid = patient["id"]
    _upload(client, pid, seed=4)

    def summary():
        r = client.get(f"/api/v1/patients/{pid}/summary", params={"task": "vertical"})
        assert r.status_code == 200, r.text
        return {(p["biceps_threshold"], p["triceps_threshold"]): p for p in r.json()["pairs"]}

    first = summary()
    assert summary() == first
    with database.session() as s:  # as a refresh of the stored outcomes would
        s.execute(update(OutcomeRow).values(metrics={"range_deg": 77.0, "sparc": -2.5}))
    changed = summary()
    assert {p["range_of_motion_deg"] for p in changed.values()} == {77.0}
    assert first[(20, 20)]["range_of_motion_deg"] != 77.0
    _upload(client, pid, seed=5, pairs=[(20.0, 20.0)])
    assert summary()[(20, 20)]["episodes"] == 4


def test_an_unknown_task_is_named_with_the_patients_tasks_in_the_api_and_the_report(
    client, patient
):
    """One check (``sessions.resolve_task`` / ``resolve_tasks``): the traces and the report say the same,
    but for a patient without sessions, where the report says so."""
    pid = patient["id"]

    def message(path: str) -> str:
        r = client.get(f"/api/v1/patients/{pid}/{path}", params={"task": "nope"})
        assert r.status_code == 404, r.text
        (err,) = r.json()["errors"]
        assert (err["code"], err["column"]) == ("not_found", "task")
        return err["message"]

    assert message("traces") == "patient P-TEST has no episodes of task 'nope'"
    assert message("report") == (
        "patient P-TEST has no episodes of task 'nope'; the patient has no sessions yet"
    )
    _upload(client, pid, seed=4)
    said = "patient P-TEST has no episodes of task 'nope'; tasks: vertical"
    assert message("traces") == said
    assert message("report") == said


def test_a_missing_task_is_asked_for_when_the_patient_has_several_or_none(client, patient):
    """``sessions.resolve_task``: a domain error (no HTTP outside backend/api) that the API
    answers 422 ``missing_task``, naming the patient's tasks."""
    pid = patient["id"]

    def error(path: str) -> dict:
        r = client.get(f"/api/v1/patients/{pid}/{path}")
        assert r.status_code == 422, r.text
        (err,) = r.json()["errors"]
        return err

    assert error("traces") == {
        "code": "missing_task",
        "message": "task is required: this patient has no sessions yet",
        "column": "task",
    }
    _upload(client, pid, seed=4)
    assert client.get(f"/api/v1/patients/{pid}/outcomes").status_code == 200  # its one task
    _upload(client, pid, seed=5, task="horizontal")
    for path in ("traces", "summary", "outcomes"):
        assert error(path)["message"] == (
            "task is required: this patient has the tasks horizontal, vertical"
        )
