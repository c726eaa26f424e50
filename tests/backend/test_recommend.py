"""The recommendation from the pair surrogate over the clinical objective, and the objective API.

Real simulated sessions go through the upload route, the stored series, the
outcome metrics, the objective and the Gaussian process; nothing is mocked.
"""

from __future__ import annotations

import pytest

from backend.ingest.writers import to_canonical_csv
from models.simulator import paper_grid, simulate_episodes

API = "/api/v1"


def _upload(client, patient_id: int, eps, name: str = "sweep.csv") -> None:  # noqa: ANN001
    r = client.post(
        f"{API}/patients/{patient_id}/sessions",
        files={"file": (name, to_canonical_csv(eps), "text/csv")},
    )
    assert r.status_code == 201, r.text


def _recommendation(client, patient_id: int, task: str = "vertical") -> dict:  # noqa: ANN001
    r = client.get(f"{API}/patients/{patient_id}/recommendations", params={"task": task})
    assert r.status_code == 200, r.text
    items = r.json()["items"]
    assert [i["task"] for i in items] == [task]
    return items[0]


def test_one_episode_per_pair_is_never_confident(client, patient):
    eps = simulate_episodes("vertical", paper_grid(), episodes_per_pair=1, duration_s=20.0, seed=3)
    _upload(client, patient["id"], eps)
    rec = _recommendation(client, patient["id"])
    assert rec["estimator"] == "surrogate"
    assert rec["confidence"] <= 0.6
    assert 0.0 <= rec["p_best"] <= 1.0
    assert (rec["biceps_threshold"], rec["triceps_threshold"]) in {
        (float(b), float(t)) for b, t in paper_grid()
    }
    assert rec["n_episodes"] == 49 and "49 recorded episodes" in rec["method"]
    assert "one episode per pair" in rec["method"]
    gap = rec["gap"]
    assert gap["ci_low"] <= gap["mean"] <= gap["ci_high"]
    assert rec["objective"]["preset"] == "balanced"
    predicted = rec["predicted"]
    assert predicted["source"] == "recorded" and predicted["episodes"] == 1
    assert set(predicted["metrics"]) >= {"effort_mean", "unintended_motion", "range_deg"}
    assert rec["current"] is None and rec["model_id"] is None and rec["stale"] is None
    assert rec["fqe"] is None


def test_repeated_clear_case_recommends_near_the_true_best(client, patient):
    from models.ground_truth import TrueValues, regret
    from models.simulator import PatientProfile

    grid = [(float(b), float(t)) for b in (20, 30, 40, 50) for t in (20, 30, 40, 50)]
    profile = PatientProfile(name="clear", description="strong, little noise", noise_abs=1.0)
    eps = simulate_episodes(
        "vertical", grid, profile=profile, episodes_per_pair=4, duration_s=20.0, seed=11
    )
    _upload(client, patient["id"], eps)
    rec = _recommendation(client, patient["id"])
    chosen = (rec["biceps_threshold"], rec["triceps_threshold"])
    truth = TrueValues(profile, "vertical", episodes=6, duration_s=20.0)
    values = truth.of(grid)
    best = max(values, key=values.get)
    assert regret(truth, grid, chosen) <= 0.3, (chosen, best, values)
    assert abs(chosen[0] - best[0]) + abs(chosen[1] - best[1]) <= 20, (chosen, best)
    assert rec["n_episodes"] == 64 and "repeated pairs" in rec["method"]
    # the same answer again (cached), and applying a pair shows it as the current one
    assert _recommendation(client, patient["id"]) == rec
    r = client.post(
        f"{API}/patients/{patient['id']}/applied",
        json={
            "task": "vertical",
            "biceps_threshold": 50,
            "triceps_threshold": 50,
            "source": "manual",
        },
    )
    assert r.status_code == 201, r.text
    current = _recommendation(client, patient["id"])["current"]
    assert current["biceps_threshold"] == 50 and current["source"] == "recorded"
    assert current["episodes"] == 4
    assert current["metrics"]["effort_mean"]["ci_low"] is not None


@pytest.mark.parametrize(
    ("body", "column"),
    [
        ({"preset": "fastest"}, "preset"),
        ({"weights": {"speed": 1.0}}, "weights.speed"),
        ({"weights": {"effort_mean": -1.0}}, "weights.effort_mean"),
        ({"weights": {"effort_mean": 0.0}}, "weights"),
        ({"bounds": {"biceps": [0, 120], "triceps": [10, 60]}}, "bounds.biceps"),
        ({"bounds": {"biceps": [10, 60], "triceps": [40, 40]}}, "bounds.triceps"),
        ({"bounds": {"biceps": [10, 60], "triceps": [50, 20]}}, "bounds.triceps"),
        ({"bounds": {"biceps": [10.5, 60], "triceps": [10, 60]}}, "bounds.biceps"),
        ({"bounds": {"biceps": [10, 60]}}, "bounds.triceps"),
        ({"bounds": {"biceps": [10, 60], "triceps": [10, 60], "wrist": [0, 1]}}, "bounds.wrist"),
        ({"rating_weight": 1.5}, "rating_weight"),
        ({"weights": {"effort_mean": 1e308}}, "weights.effort_mean"),
        ({"weights": {"effort_mean": 1000.5}}, "weights.effort_mean"),
    ],
)
def test_bad_objective_is_refused_and_stores_nothing(client, patient, body, column):
    url = f"{API}/patients/{patient['id']}/objective"
    good = {"task": "vertical", "preset": "least_effort"}
    assert client.put(url, json=good).status_code == 200
    r = client.put(url, json={"task": "vertical", **body})
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["column"] == column, r.json()
    after = client.get(url, params={"task": "vertical"}).json()
    assert after["stored"] and after["preset"] == "least_effort" and after["bounds"] is None
    other = client.put(url, json={"task": "horizontal", **body})
    assert other.status_code == 422
    assert client.get(url, params={"task": "horizontal"}).json()["stored"] is False


def test_objective_round_trip_and_it_shapes_the_recommendation(client, patient, key_client):
    url = f"{API}/patients/{patient['id']}/objective"
    default = client.get(url, params={"task": "vertical"}).json()
    assert default["stored"] is False and default["preset"] == "balanced"
    assert set(default["presets"]) == {
        "balanced",
        "least_effort",
        "least_unintended_motion",
        "largest_range",
    }
    assert "unintended_motion" in {m["name"] for m in default["metrics"]}
    support = {m["name"]: m["support"] for m in default["metrics"]}
    assert support["range_deg"] == {"lower": 0.0, "upper": 145.0}
    assert support["sparc"] == {"lower": None, "upper": 0.0}
    bounds = {"biceps": [20, 40], "triceps": [20, 40]}
    r = client.put(
        url,
        json={"task": "vertical", "weights": {"effort_mean": 2, "range_deg": 1}, "bounds": bounds},
    )
    assert r.status_code == 200, r.text
    got = client.get(url, params={"task": "vertical"}).json()
    # weights are relative: stored normalised (2:1 is 2/3 and 1/3)
    assert got["preset"] == "custom"
    assert got["weights"] == pytest.approx({"effort_mean": 2 / 3, "range_deg": 1 / 3})
    assert got["bounds"] == bounds and got["updated_by"]
    eps = simulate_episodes(
        "vertical",
        [(b, t) for b in (20.0, 30.0, 50.0) for t in (20.0, 30.0, 50.0)],
        episodes_per_pair=2,
        duration_s=15.0,
        seed=5,
    )
    _upload(client, patient["id"], eps)
    rec = _recommendation(client, patient["id"])
    assert rec["objective"]["preset"] == "custom"
    assert rec["objective"]["weights"] == pytest.approx({"effort_mean": 2 / 3, "range_deg": 1 / 3})
    assert rec["biceps_threshold"] <= 40 and rec["triceps_threshold"] <= 40  # the bounds hold
    # scopes: the objective is read with the recommendations and set as a model write
    reader = key_client(["recommendations:read"])
    assert reader.get(url, params={"task": "vertical"}).status_code == 200
    assert reader.put(url, json={"task": "vertical", "preset": "balanced"}).status_code == 403
    writer = key_client(["models:write"])
    assert writer.put(url, json={"task": "vertical", "preset": "balanced"}).status_code == 200


def test_assessment_is_cached_by_evidence_and_objective(client, patient, database):
    from backend.db import PatientRow
    from backend.errors import Invalid, NoData
    from backend.recommendations.assessment import assess_task
    from backend.recommendations.evidence import load_evidence
    from models.objective import Objective

    grid = [(b, t) for b in (20.0, 35.0, 50.0) for t in (20.0, 35.0, 50.0)]
    _upload(
        client,
        patient["id"],
        simulate_episodes("vertical", grid, episodes_per_pair=2, duration_s=12.0, seed=1),
    )
    with database.session() as s:
        p = s.get(PatientRow, patient["id"])
        first = assess_task(load_evidence(p, "vertical", db=s))
        again = assess_task(load_evidence(p, "vertical", db=s))
        assert again.raw is first.raw and again.surrogate is first.surrogate  # cached
        assert again.evidence.outcomes and again.evidence is not first.evidence  # its own
        from backend.recommendations.assessment import _CACHE

        kept = _CACHE.get(first.evidence.fingerprint(0))
        assert kept is not None and kept.evidence.outcomes == ()  # kept without the metrics
        assert kept.evidence.n_episodes == 18 and kept.evidence.counts == first.evidence.counts
        other = assess_task(
            load_evidence(p, "vertical", db=s, objective=Objective.make("largest_range"))
        )
        assert other is not first
        ev = first.evidence
        assert ev.pairs.shape == (18, 2) and len(ev.scores) == ev.n_episodes == 18
        assert first.require().n_episodes == 18
        outside = assess_task(
            load_evidence(p, "vertical", db=s, bounds={"biceps": [60, 70], "triceps": [60, 70]})
        )
        assert len(outside.pairs) == 9  # the recorded pairs are still scored ...
        with pytest.raises(Invalid) as exc:  # ... but none can be recommended
            outside.require()
        assert exc.value.column == "bounds"
        with pytest.raises(NoData) as exc:
            assess_task(load_evidence(p, "horizontal", db=s))
        assert exc.value.column == "task"
    # new data: a new estimate over every episode
    _upload(
        client,
        patient["id"],
        simulate_episodes("vertical", grid[:3], episodes_per_pair=1, duration_s=12.0, seed=2),
        "more.csv",
    )
    with database.session() as s:
        again = assess_task(load_evidence(s.get(PatientRow, patient["id"]), "vertical", db=s))
        assert again is not first and again.evidence.n_episodes == 21


def test_fqe_values_are_read_beside_the_recommendation():
    from types import SimpleNamespace

    from backend.recommendations.answer import fqe_at as _fqe

    rows = [
        {
            "biceps_threshold": 20.0,
            "triceps_threshold": 20.0,
            "mean": 0.4,
            "ci_low": 0.3,
            "ci_high": 0.5,
        },
        {
            "biceps_threshold": 30.0,
            "triceps_threshold": 20.0,
            "mean": 0.7,
            "ci_low": 0.6,
            "ci_high": 0.8,
        },
    ]
    model = SimpleNamespace(id=7, evaluation={"pair_values": {"vertical": rows}})
    got = _fqe(model, "vertical", (22, 20))  # unrecorded: the nearest recorded pair answers
    assert got["model_id"] == 7 and got["value_at"] == [20.0, 20.0]
    assert got["value"] == {"mean": 0.4, "ci_low": 0.3, "ci_high": 0.5}
    assert got["best"]["biceps_threshold"] == 30.0 and got["best"]["value"]["mean"] == 0.7
    assert _fqe(model, "horizontal", (20, 20)) is None  # no values for the task
    legacy = SimpleNamespace(id=8, evaluation={"td_error": 0.1})
    assert _fqe(legacy, "vertical", (20, 20)) is None and _fqe(None, "vertical", (20, 20)) is None


def test_a_stored_objective_that_cannot_be_used_is_a_409_naming_it_on_every_reader(
    client, patient, database
):
    """An objective stored before the weights were bounded (or a metric retired since)
    must not turn the patient's pages into 500s: every reader says what to fix."""
    from sqlalchemy import update

    from backend.db import ObjectiveRow

    grid = [(b, t) for b in (20.0, 35.0) for t in (20.0, 35.0)]
    _upload(client, patient["id"], simulate_episodes("vertical", grid, duration_s=12.0, seed=4))
    url = f"{API}/patients/{patient['id']}/objective"
    assert (
        client.put(url, json={"task": "vertical", "weights": {"effort_mean": 1}}).status_code == 200
    )
    with database.session() as s:  # what an older version could store
        s.execute(update(ObjectiveRow).values(weights={"effort_mean": 1e308, "range_deg": 1e308}))
        s.commit()
    pid = patient["id"]
    for r in (
        client.get(f"{API}/patients/{pid}/recommendations"),
        client.get(f"{API}/patients/{pid}/outcomes", params={"task": "vertical"}),
        client.post(f"{API}/patients/{pid}/proposals", json={"task": "vertical"}),
        client.get(f"{API}/patients/{pid}/report"),
        client.get(f"{API}/patients/{pid}/fhir"),
        client.get(url, params={"task": "vertical"}),
    ):
        assert r.status_code == 409, (r.request.url, r.status_code, r.text)
        err = r.json()["errors"][0]
        assert err["column"].startswith("objective") and "vertical" in err["message"]
    # storing a valid objective again makes every page answer
    assert client.put(url, json={"task": "vertical", "preset": "balanced"}).status_code == 200
    assert client.get(f"{API}/patients/{pid}/recommendations").status_code == 200
