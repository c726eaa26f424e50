"""One assessment per task: the same pair shows the same number with the same interval in
every answer (the outcomes heatmap, the recommendation card and its alternatives, the
proposals' best so far, the fitting report and the FHIR export).

A real simulated patient goes through the upload route, the stored outcomes, the
objective and the fitted surface; nothing is mocked.
"""

from __future__ import annotations

import pytest

from backend.ingest.writers import to_canonical_csv
from models.simulator import simulate_episodes

API = "/api/v1"
TASK = "vertical"


@pytest.fixture
def recorded(client, patient) -> int:
    # an irregular design, as a fitting records: some pairs twice, some once
    pairs = [(20, 20), (20, 35), (35, 20), (35, 35), (50, 20), (50, 50), (28, 42)]
    eps = simulate_episodes(TASK, pairs, episodes_per_pair=2, duration_s=12.0, seed=11)
    eps += simulate_episodes(TASK, pairs[:3], episodes_per_pair=1, duration_s=12.0, seed=12)
    r = client.post(
        f"{API}/patients/{patient['id']}/sessions",
        files={"file": ("fit.csv", to_canonical_csv(eps), "text/csv")},
    )
    assert r.status_code == 201, r.text
    return patient["id"]


def _key(d: dict) -> tuple[float, float]:
    return (float(d["biceps_threshold"]), float(d["triceps_threshold"]))


def test_every_answer_shows_one_number_per_pair(client, recorded, database) -> None:
    _one_number_per_pair(client, recorded, database)


def test_with_preferences_every_answer_still_shows_one_number_per_pair(
    client, recorded, database
) -> None:
    """Preferences move the surface (the heatmap's numbers of the compared pairs change),
    and every answer moves with it: still one number per pair everywhere."""
    pid = recorded
    url = f"{API}/patients/{pid}/preferences"

    def heat() -> dict:
        body = client.get(f"{API}/patients/{pid}/outcomes", params={"task": TASK}).json()
        return {_key(p): p["score"]["mean"] for p in body["pairs"]}

    before = heat()
    for body in (
        {"task": TASK, "better": [20, 20], "worse": [35, 35]},
        {"task": TASK, "better": [20, 20], "worse": [35, 35]},
        {"task": TASK, "better": [50, 20], "worse": [20, 35], "same": True},
    ):
        assert client.post(url, json=body).status_code == 201
    after = heat()
    moved = after[(20.0, 20.0)] - after[(35.0, 35.0)]
    assert moved > before[(20.0, 20.0)] - before[(35.0, 35.0)]
    assert abs(after[(50.0, 20.0)] - after[(20.0, 35.0)]) < abs(
        before[(50.0, 20.0)] - before[(20.0, 35.0)]
    )
    _one_number_per_pair(client, pid, database)
    proposals = client.post(f"{API}/patients/{pid}/proposals", json={"task": TASK}).json()
    if proposals["compare"] is not None:  # two recorded pairs, never one twice
        recorded_pairs = set(after)
        a, b = (tuple(map(float, proposals["compare"][k])) for k in ("a", "b"))
        assert a != b and {a, b} <= recorded_pairs and proposals["compare"]["why"]
    # deleting them gives the first answer back (the fingerprint carries the preferences)
    for item in client.get(url).json()["items"]:
        assert client.delete(f"{url}/{item['id']}").status_code == 204
    assert heat() == before


def _one_number_per_pair(client, pid, database) -> None:
    outcomes = client.get(f"{API}/patients/{pid}/outcomes", params={"task": TASK}).json()
    heat = {_key(p): p["score"] for p in outcomes["pairs"]}
    assert all(s is not None for s in heat.values())
    (rec,) = client.get(f"{API}/patients/{pid}/recommendations", params={"task": TASK}).json()[
        "items"
    ]
    proposals = client.post(f"{API}/patients/{pid}/proposals", json={"task": TASK}).json()
    best = proposals["best_so_far"]

    # the card's pair and the proposals' best so far: one pair, one interval
    assert _key(best) == _key(rec)
    assert best["score"] == rec["score"]
    assert rec["value"] == rec["score"]["mean"]
    assert proposals["confidence"] == rec["confidence"]
    # the heatmap's score of a recorded pair is the card's (and the alternatives')
    if _key(rec) in heat:
        assert heat[_key(rec)] == rec["score"]
    assert rec["alternatives"], "a 7-pair design has alternatives"
    for alt in rec["alternatives"]:
        assert alt["value"] == alt["score"]["mean"]
        if _key(alt) in heat:
            assert heat[_key(alt)] == alt["score"]
    # the runner-up is the first alternative, and the gap is to it
    assert rec["runner_up"] == [
        rec["alternatives"][0]["biceps_threshold"],
        rec["alternatives"][0]["triceps_threshold"],
    ]
    assert rec["gap"]["ci_low"] <= rec["gap"]["mean"] <= rec["gap"]["ci_high"]

    # the report reads the same answers
    from backend.db import PatientRow
    from backend.report.collect import collect

    with database.session() as s:
        report = collect(s.get(PatientRow, pid), db=s)
    (t,) = [t for t in report.tasks if t.task == TASK]
    assert t.recommendation["score"] == rec["score"]
    assert t.recommendation["confidence"] == rec["confidence"]
    shown = {p.pair: p.metrics.get("score") for p in t.pairs}
    for pair, score in heat.items():
        v = shown[pair]
        assert (v.mean, v.ci_low, v.ci_high) == (score["mean"], score["ci_low"], score["ci_high"])

    # FHIR: the request carries the card's pair, score, interval and confidence
    bundle = client.get(f"{API}/patients/{pid}/fhir").json()
    (req,) = [
        e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == "DeviceRequest"
    ]
    got = {}
    for p in req["parameter"]:
        code = p["code"]["coding"][0]["code"]
        got[code] = p.get("valueQuantity", {}).get("value", p.get("valueRange"))
    assert (got["biceps-threshold"], got["triceps-threshold"]) == _key(rec)
    assert got["confidence"] == rec["confidence"]
    assert got["expected-score"] == rec["score"]["mean"]
    assert got["expected-score-range"]["low"]["value"] == rec["score"]["ci_low"]
    assert got["expected-score-range"]["high"]["value"] == rec["score"]["ci_high"]


def test_confidence_is_defined_once(client, recorded) -> None:
    from backend.recommendations.answer import CONFIDENCE_DEFINITION

    (rec,) = client.get(f"{API}/patients/{recorded}/recommendations").json()["items"]
    assert rec["definitions"]["confidence"] == CONFIDENCE_DEFINITION
    bundle = client.get(f"{API}/patients/{recorded}/fhir").json()
    text = str(bundle)
    assert CONFIDENCE_DEFINITION in text
