"""GET /patients/{id}/rounds: a fitting's rounds from stored upload times, each replaying the
proposals answer on the evidence as it stood after it (backend.rounds, ADR 0023)."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import select

from backend.errors import Invalid
from backend.rounds import split_rounds
from tests.backend.test_api_proposals import ask, upload_simulated
from tests.conftest import table_counts

TASK = "vertical"
T0 = dt.datetime(2026, 3, 2, 9, 0, tzinfo=dt.UTC)
ROUND_1 = [(20, 20), (50, 50), (20, 50)]
ROUND_2 = [(50, 20), (35, 35)]
ROUND_3 = [(35, 35), (40, 30)]


def at(seconds: float) -> dt.datetime:
    return T0 + dt.timedelta(seconds=seconds)


def test_a_new_round_starts_after_a_gap_longer_than_the_setting():
    uploads = [(1, at(0)), (2, at(4)), (3, at(70)), (4, at(71)), (5, at(200)), (6, at(260))]
    rounds = split_rounds(uploads, 60)
    assert [[sid for sid, _ in r] for r in rounds] == [[1, 2], [3, 4], [5, 6]]
    # exactly the gap still belongs to the round; ordered by id whatever the input order
    assert [[s for s, _ in r] for r in split_rounds(list(reversed(uploads)), 129)] == [
        [1, 2, 3, 4, 5, 6]
    ]
    # an upload stored out of order (two at once) does not open a round of its own
    assert len(split_rounds([(1, at(0)), (2, at(30)), (3, at(29)), (4, at(80))], 60)) == 1
    assert split_rounds([], 60) == []
    with pytest.raises(Invalid) as e:
        split_rounds(uploads, 0)
    assert e.value.column == "gap_s"


def _record_rounds(client, database, patient_id, rounds, *, seed0=0):
    """Upload each round's pairs, one file per pair, then date the uploads as a fitting would:
    a round's files seconds apart, the rounds ten minutes apart (the recording between)."""
    from backend.db import SessionRow

    ids = []
    for k, pairs in enumerate(rounds):
        batch = []
        for b, t in pairs:
            s = upload_simulated(
                client, patient_id, [(b, t)], seed=seed0 + k, name=f"r{k + 1}-{b}-{t}.csv"
            )
            batch.append(s["id"])
        ids.append(batch)
    with database.session() as s:
        for k, batch in enumerate(ids):
            for j, sid in enumerate(batch):
                s.get(SessionRow, sid).created_at = at(600 * k + 5 * j)
        s.commit()
    return ids


def rounds_of(client, patient_id, task=TASK):
    return client.get(f"/api/v1/patients/{patient_id}/rounds", params={"task": task})


def test_each_round_replays_the_card_on_the_evidence_after_it(client, database):
    full = client.post("/api/v1/patients", json={"code": "P-ROUNDS"}).json()
    _record_rounds(client, database, full["id"], [ROUND_1, ROUND_2, ROUND_3])
    before = table_counts(database)
    r = rounds_of(client, full["id"])
    assert r.status_code == 200, r.text
    # reading the rounds wrote nothing (the audit entries aside: every request has one)
    assert table_counts(database) == before
    out = r.json()
    assert out["task"] == TASK and out["round_gap_s"] == 60 and out["stop_regret"] == 0.1
    got = out["rounds"]
    assert [g["round"] for g in got] == [1, 2, 3]
    assert [g["sessions"] for g in got] == [3, 2, 2]
    assert [g["episodes"] for g in got] == [6, 4, 4]
    assert [g["episodes_total"] for g in got] == [6, 10, 14]
    for g, pairs in zip(got, [ROUND_1, ROUND_2, ROUND_3], strict=True):
        assert [(p["biceps_threshold"], p["triceps_threshold"]) for p in g["pairs"]] == pairs
        assert all(p["episodes"] == 2 for p in g["pairs"])
        assert dt.datetime.fromisoformat(g["started_at"]) <= dt.datetime.fromisoformat(
            g["ended_at"]
        )
    assert dt.datetime.fromisoformat(got[1]["started_at"]) == at(600)

    # the last round is the card's answer now; each earlier one the answer of a patient with
    # only the rounds up to it (the same evidence)
    for k in range(3):
        if k == 2:
            pid = full["id"]
        else:
            part = client.post("/api/v1/patients", json={"code": f"P-ROUNDS-{k + 1}"}).json()
            _record_rounds(client, database, part["id"], [ROUND_1, ROUND_2, ROUND_3][: k + 1])
            pid = part["id"]
        card = ask(client, pid).json()
        g = got[k]
        best = g["best_so_far"]
        assert (best["biceps_threshold"], best["triceps_threshold"]) == (
            card["best_so_far"]["biceps_threshold"],
            card["best_so_far"]["triceps_threshold"],
        )
        assert best["score"] == pytest.approx(card["best_so_far"]["score"])
        assert best["confirmed"] == (card["confirmation"]["status"] == "confirmed")
        assert best["episodes"] == card["confirmation"]["episodes"]
        assert g["stop"] == card["stop"] and g["stop_reason"] == card["stop_reason"]
        assert g["expected_regret"] == pytest.approx(card["expected_regret"])
        assert g["confidence"] == pytest.approx(card["confidence"])
    # a round whose best pair was recorded once is not one to stop on
    assert all(not g["stop"] for g in got if not g["best_so_far"]["confirmed"])


def test_uploads_close_together_are_one_round_and_no_episodes_no_rounds(client, patient):
    out = rounds_of(client, patient["id"], "a task never recorded")
    assert out.status_code == 200, out.text
    assert out.json()["rounds"] == []
    upload_simulated(client, patient["id"], [(20, 20)], name="a.csv")
    upload_simulated(client, patient["id"], [(50, 50)], name="b.csv", seed=1)
    [only] = rounds_of(client, patient["id"]).json()["rounds"]
    assert only["sessions"] == 2 and only["episodes_total"] == 4


def test_a_round_outside_todays_bounds_says_so(client, database, patient):
    _record_rounds(client, database, patient["id"], [[(20, 20), (22, 24)], [(50, 50), (48, 52)]])
    r = client.put(
        f"/api/v1/patients/{patient['id']}/objective",
        json={"task": TASK, "bounds": {"biceps": [40, 65], "triceps": [40, 65]}},
    )
    assert r.status_code == 200, r.text
    first, second = rounds_of(client, patient["id"]).json()["rounds"]
    assert first["best_so_far"] is None and first["stop"] is False
    assert "widen the bounds or record inside them" in first["stop_reason"]
    assert first["expected_regret"] is None
    assert second["best_so_far"] is not None


@pytest.mark.parametrize(
    ("params", "word"),
    [
        ({}, "task"),
        ({"task": ""}, "task"),
        ({"task": "=cmd"}, "task"),
        ({"task": "x" * 65}, "task"),
    ],
)
def test_a_bad_task_is_named(client, patient, params, word):
    r = client.get(f"/api/v1/patients/{patient['id']}/rounds", params=params)
    assert r.status_code == 422, r.text
    assert any(word in (e.get("column") or "") + e["message"] for e in r.json()["errors"])


def test_scoped_like_the_proposals(client, client_as, patient, database):
    from backend.db import SessionRow

    upload_simulated(client, patient["id"], [(20, 20)])
    other = client_as("clinician", "someone-else")
    r = other.get(f"/api/v1/patients/{patient['id']}/rounds", params={"task": TASK})
    assert r.status_code == 404, r.text
    assert rounds_of(client, 999_999).status_code == 404
    with database.session() as s:
        assert s.scalars(select(SessionRow.id)).all()  # the patient's data is there


def test_a_past_round_counts_only_the_preferences_recorded_before_the_next_round(client, database):
    """What the patient felt after round 3 does not re-tell rounds 1 and 2: a round replays
    the preferences recorded before the next round's first upload (``Evidence.upto``)."""
    from backend.db import PreferenceRow

    p = client.post("/api/v1/patients", json={"code": "P-ROUNDS-PREF"}).json()
    _record_rounds(client, database, p["id"], [ROUND_1, ROUND_2, ROUND_3])
    before = rounds_of(client, p["id"]).json()["rounds"]
    for better, worse in [((20, 20), (50, 50)), ((20, 20), (20, 50)), ((50, 20), (50, 50))]:
        r = client.post(
            f"/api/v1/patients/{p['id']}/preferences",
            json={"task": TASK, "better": list(better), "worse": list(worse)},
        )
        assert r.status_code == 201, r.text
    with database.session() as s:  # felt after round 3's uploads
        for row in s.scalars(select(PreferenceRow).where(PreferenceRow.patient_id == p["id"])):
            row.created_at = at(1200 + 60)
        s.commit()
    after = rounds_of(client, p["id"]).json()["rounds"]
    assert after[:2] == before[:2]
    # the newest round does count them: its surface moved
    assert after[2] != before[2]
