"""Preferences: which of two recorded pairs felt better, stored per patient and task, audited,
validated (each error naming its field), listed, deleted; scope sessions:write."""

from __future__ import annotations

import pytest

from backend.demo import write_format
from models.simulator import simulate_episodes
from tests.conftest import table_counts

PAIRS = [(20.0, 20.0), (20.0, 40.0), (40.0, 20.0)]


@pytest.fixture
def uploaded(client, patient):
    eps = simulate_episodes("vertical", PAIRS, episodes_per_pair=2, duration_s=8.0, seed=5)
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("sim.csv", write_format(eps, "canonical"), "text/csv")},
        data={"task": "vertical"},
    )
    assert r.status_code == 201, r.text
    return r.json()


def _url(patient) -> str:
    return f"/api/v1/patients/{patient['id']}/preferences"


def test_a_preference_is_stored_listed_audited_and_deleted(client, patient, uploaded, database):
    r = client.post(
        _url(patient),
        json={"task": "vertical", "better": [20, 40], "worse": [40, 20], "note": "smoother"},
    )
    assert r.status_code == 201, r.text
    first = r.json()
    assert first["better"] == [20.0, 40.0] and first["worse"] == [40.0, 20.0]
    assert first["same"] is False and first["note"] == "smoother"
    assert first["created_by"].startswith("user:") and first["created_by_name"] == "admin"
    r = client.post(
        _url(patient),
        json={"task": "vertical", "better": [20, 20], "worse": [20, 40], "same": True},
    )
    assert r.status_code == 201, r.text
    second = r.json()
    listed = client.get(_url(patient), params={"task": "vertical"}).json()
    assert listed["total"] == 2 and [i["id"] for i in listed["items"]] == [
        second["id"],
        first["id"],
    ]
    assert client.get(_url(patient), params={"task": "horizontal"}).json()["total"] == 0
    audit = client.get("/api/v1/audit", params={"patient": patient["id"]}).json()["items"]
    actions = [i["action"] for i in audit]
    assert actions.count("record_preference") == 2 and "list_preferences" in actions
    assert client.delete(f"{_url(patient)}/{first['id']}").status_code == 204
    left = client.get(_url(patient)).json()
    assert [i["id"] for i in left["items"]] == [second["id"]]
    r = client.delete(f"{_url(patient)}/{first['id']}")
    assert r.status_code == 404 and "preference" in r.text
    audit = client.get("/api/v1/audit", params={"patient": patient["id"]}).json()["items"]
    assert [i["action"] for i in audit].count("delete_preference") == 2
    assert table_counts(database)["preference"] == 1


@pytest.mark.parametrize(
    ("body", "status", "field"),
    [
        ({"better": [20, 40], "worse": [20, 40]}, 422, "worse"),  # the same pair twice
        ({"better": [20, 40, 1], "worse": [40, 20]}, 422, "better"),
        ({"better": [20, 140], "worse": [40, 20]}, 422, "better"),  # past the device's limit
        ({"better": [20, 40], "worse": [-1, 20]}, 422, "worse"),
        ({"better": [20, 40], "worse": "40,20"}, 422, "worse"),
        ({"better": [20, 40]}, 422, "worse"),  # missing
        ({"better": [25, 40], "worse": [40, 20]}, 404, "better"),  # never recorded
        ({"better": [20, 40], "worse": [40, 25]}, 404, "worse"),
        ({"better": [20, 40], "worse": [40, 20], "extra": 1}, 422, "extra"),
    ],
)
def test_bad_preferences_are_refused_naming_the_field_and_store_nothing(
    client, patient, uploaded, database, body, status, field
):
    before = table_counts(database)
    r = client.post(_url(patient), json={"task": "vertical", **body})
    assert r.status_code == status, r.text
    assert field in {e.get("column") for e in r.json()["errors"]} or field in r.text
    assert table_counts(database) == before


def test_a_preference_of_another_task_or_patient_is_refused(
    client, client_as, patient, uploaded, database
):
    before = table_counts(database)
    r = client.post(
        _url(patient), json={"task": "horizontal", "better": [20, 40], "worse": [40, 20]}
    )
    assert r.status_code in (404, 422) and "horizontal" in r.text
    other = client.post("/api/v1/patients", json={"code": "P-OTHER"}).json()
    made = client.post(
        _url(patient), json={"task": "vertical", "better": [20, 40], "worse": [40, 20]}
    ).json()
    # another patient's path cannot delete it
    assert client.delete(f"{_url(other)}/{made['id']}").status_code == 404
    # a clinician who may not see the patient: it does not exist for them
    stranger = client_as("clinician")
    r = stranger.post(
        _url(patient), json={"task": "vertical", "better": [20, 40], "worse": [40, 20]}
    )
    assert r.status_code == 404
    assert stranger.get(_url(patient)).status_code == 404
    counts = table_counts(database)
    assert counts["preference"] == before["preference"] + 1


def test_recording_a_preference_needs_sessions_write(client, client_as, patient, uploaded):
    viewer = client_as("viewer")
    client.post(f"/api/v1/patients/{patient['id']}/access/{viewer.user_id}")
    body = {"task": "vertical", "better": [20, 40], "worse": [40, 20]}
    assert viewer.get(_url(patient)).status_code == 200
    assert viewer.post(_url(patient), json=body).status_code == 403
    made = client.post(_url(patient), json=body).json()
    assert viewer.delete(f"{_url(patient)}/{made['id']}").status_code == 403


def test_the_schema_states_the_rules(client):
    schema = client.get("/api/v1/openapi.json").json()
    post = schema["paths"]["/api/v1/patients/{patient_id}/preferences"]["post"]
    assert post["x-scope"] == "sessions:write"
    body = schema["components"]["schemas"]["PreferenceCreate"]
    assert set(body["required"]) == {"task", "better", "worse"}
    assert body["additionalProperties"] is False
    better = body["properties"]["better"]
    assert better["minItems"] == better["maxItems"] == 2
    assert all(i["minimum"] == 0 and i["maximum"] == 100 for i in better["prefixItems"])
    assert "differ" in body["description"] and "recorded for the task" in body["description"]
    delete = schema["paths"]["/api/v1/patients/{patient_id}/preferences/{preference_id}"]
    assert delete["delete"]["x-scope"] == "sessions:write"


def test_the_proposals_may_ask_to_compare_two_recorded_pairs(client, patient):
    """Four neighbouring pairs, one episode each, that the surface cannot order: the
    proposals' compare names two different recorded pairs and why; its answer is a valid
    preference, and the next question is another pair."""
    close = [(30.0, 30.0), (32.0, 30.0), (30.0, 32.0), (32.0, 32.0)]
    eps = simulate_episodes("vertical", close, episodes_per_pair=1, duration_s=8.0, seed=5)
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("close.csv", write_format(eps, "canonical"), "text/csv")},
        data={"task": "vertical"},
    )
    assert r.status_code == 201, r.text
    r = client.post(f"/api/v1/patients/{patient['id']}/proposals", json={"task": "vertical"})
    assert r.status_code == 200, r.text
    ask = r.json()["compare"]
    assert ask is not None  # this recording cannot order its best pairs yet
    a, b = tuple(map(float, ask["a"])), tuple(map(float, ask["b"]))
    assert a != b and {a, b} <= set(close) and "felt better" in ask["why"]
    body = {"task": "vertical", "better": ask["b"], "worse": ask["a"]}
    assert client.post(_url(patient), json=body).status_code == 201
    again = client.post(f"/api/v1/patients/{patient['id']}/proposals", json={"task": "vertical"})
    nxt = again.json()["compare"]
    if nxt is not None:  # a pair not compared yet comes first
        assert {tuple(nxt["a"]), tuple(nxt["b"])} != {tuple(ask["a"]), tuple(ask["b"])}


def test_the_assessment_counts_the_newest_preferences_in_the_order_recorded(
    client, patient, uploaded, database, monkeypatch
):
    from backend import preferences
    from backend.db import PatientRow

    monkeypatch.setattr(preferences, "COUNTED", 2)
    for better, worse in (([20, 20], [20, 40]), ([20, 40], [40, 20]), ([40, 20], [20, 20])):
        body = {"task": "vertical", "better": better, "worse": worse}
        assert client.post(_url(patient), json=body).status_code == 201
    with database.session() as s:
        got = preferences.preferences_of(s.get(PatientRow, patient["id"]), "vertical", db=s)
    assert [(p.better, p.worse) for p in got] == [
        ((20.0, 40.0), (40.0, 20.0)),
        ((40.0, 20.0), (20.0, 20.0)),
    ]


def test_a_deleted_patient_takes_its_preferences_with_it(client, patient, uploaded, database):
    body = {"task": "vertical", "better": [20, 40], "worse": [40, 20]}
    assert client.post(_url(patient), json=body).status_code == 201
    assert table_counts(database)["preference"] == 1
    assert client.delete(f"/api/v1/patients/{patient['id']}").status_code == 204
    assert table_counts(database)["preference"] == 0


def test_a_deleted_session_leaves_what_the_patient_felt(client, patient, uploaded, database):
    """ADR 0031: a preference is the patient's own report, not part of a recording, so
    deleting the session that recorded one of its pairs keeps it; the assessment still
    answers, recommends a pair that is still recorded, and counts the preference."""
    eps = simulate_episodes("vertical", [(30.0, 30.0)], episodes_per_pair=2, duration_s=8.0, seed=6)
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("more.csv", write_format(eps, "canonical"), "text/csv")},
        data={"task": "vertical"},
    )
    assert r.status_code == 201, r.text
    extra = r.json()
    body = {"task": "vertical", "better": [30, 30], "worse": [20, 20], "note": "steadier"}
    assert client.post(_url(patient), json=body).status_code == 201
    outcomes = f"/api/v1/patients/{patient['id']}/outcomes"

    def heat() -> dict:
        got = client.get(outcomes, params={"task": "vertical"}).json()["pairs"]
        return {(p["biceps_threshold"], p["triceps_threshold"]): p["score"]["mean"] for p in got}

    assert (30.0, 30.0) in heat()  # scored while it is recorded
    assert client.delete(f"/api/v1/sessions/{extra['id']}").status_code == 204
    assert table_counts(database)["preference"] == 1
    (kept,) = client.get(_url(patient), params={"task": "vertical"}).json()["items"]
    assert kept["better"] == [30.0, 30.0] and kept["note"] == "steadier"
    after = heat()
    assert set(after) == set(PAIRS)  # (30, 30) is no longer recorded
    rec = client.get(
        f"/api/v1/patients/{patient['id']}/recommendations", params={"task": "vertical"}
    )
    assert rec.status_code == 200, rec.text
    (card,) = rec.json()["items"]
    assert (card["biceps_threshold"], card["triceps_threshold"]) in set(PAIRS)
    # the preference still counts: deleting it moves the surface at (20, 20), which it
    # said felt worse than (30, 30)
    assert client.delete(f"{_url(patient)}/{kept['id']}").status_code == 204
    assert heat()[(20.0, 20.0)] > after[(20.0, 20.0)]
