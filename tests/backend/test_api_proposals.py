"""POST /patients/{id}/proposals: what to record next, the best so far and the stop rule."""

from __future__ import annotations

import subprocess
import sys

import pytest
from sqlalchemy import select

from backend.ingest.writers import to_canonical_csv
from models.simulator import simulate_episodes
from tests.conftest import table_counts

TASK = "vertical"


def upload_simulated(client, patient_id, pairs, *, task=TASK, per_pair=2, seed=0, name="s.csv"):
    eps = simulate_episodes(task, pairs, episodes_per_pair=per_pair, duration_s=20.0, seed=seed)
    r = client.post(
        f"/api/v1/patients/{patient_id}/sessions",
        files={"file": (name, to_canonical_csv(eps), "text/csv")},
        data={"task": task},
    )
    assert r.status_code == 201, r.text
    return r.json()


def ask(client, patient_id, **body):
    body.setdefault("task", TASK)
    return client.post(f"/api/v1/patients/{patient_id}/proposals", json=body)


def inside(pair, bounds):
    return (
        bounds["biceps"][0] <= pair["biceps_threshold"] <= bounds["biceps"][1]
        and bounds["triceps"][0] <= pair["triceps_threshold"] <= bounds["triceps"][1]
    )


def test_no_episodes_gives_a_space_filling_start_in_the_default_bounds(client, patient):
    r = ask(client, patient["id"], task="a task never recorded", count=6)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["task"] == "a task never recorded"
    assert out["method"] == "space-filling start"
    assert out["best_so_far"] is None and out["stop"] is False and out["messages"] == []
    assert out["episodes_recorded"] == 0
    assert out["bounds"] == {"biceps": [10, 65], "triceps": [10, 65]}
    assert out["bounds_source"] == "default"
    got = {(p["biceps_threshold"], p["triceps_threshold"]) for p in out["proposals"]}
    assert len(got) == 6  # distinct
    for p in out["proposals"]:
        assert isinstance(p["biceps_threshold"], int) and isinstance(p["triceps_threshold"], int)
        assert inside(p, out["bounds"])
        assert p["expected_improvement"] is None and "space-filling" in p["why"]
    # spread out: not all in one quarter of the box
    b = [p[0] for p in got]
    t = [p[1] for p in got]
    assert max(b) - min(b) >= 20 and max(t) - min(t) >= 20


def test_best_so_far_is_the_recommendation_and_the_answer_is_deterministic(
    client, patient, database
):
    from backend.db import PatientRow
    from backend.recommendations.assessment import assess_task
    from backend.recommendations.evidence import load_evidence

    grid = [(b, t) for b in (20, 35, 50) for t in (20, 35, 50)]
    upload_simulated(client, patient["id"], grid)
    bounds = {"biceps": [15, 55], "triceps": [15, 55]}
    r = ask(client, patient["id"], count=3, bounds=bounds, seed=7)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["method"] == "qLogNEI"
    assert out["episodes_recorded"] == 18 and out["episodes_outside_bounds"] == 0
    assert out["bounds"] == bounds and out["bounds_source"] == "request"
    assert len(out["proposals"]) == 3
    for p in out["proposals"]:
        assert inside(p, bounds)
        assert p["expected_improvement"] >= 0 and p["why"]
    with database.session() as s:
        pat = s.get(PatientRow, patient["id"])
        a = assess_task(load_evidence(pat, TASK, db=s, bounds=bounds), seed=7)
    best = out["best_so_far"]
    assert (best["biceps_threshold"], best["triceps_threshold"]) == a.recommended.pair
    assert best["score"] == pytest.approx(a.recommended.interval())
    assert out["confidence"] == pytest.approx(a.confidence)
    assert best["score"]["ci_low"] <= best["score"]["mean"] <= best["score"]["ci_high"]
    assert isinstance(out["stop"], bool) and out["stop_reason"]
    assert out["predicted_gap"] >= 0 and out["expected_regret"] >= 0
    assert (out["expected_regret"] < 0.1 or out["confidence"] >= 0.9) == out["stop"]
    again = ask(client, patient["id"], count=3, bounds=bounds, seed=7).json()
    assert again == out


def test_the_full_grid_and_episodes_outside_the_bounds(client, patient):
    grid = [(b, t) for b in range(20, 51, 5) for t in range(20, 51, 5)]
    upload_simulated(client, patient["id"], grid, per_pair=1)
    out = ask(client, patient["id"], count=10).json()
    assert out["episodes_recorded"] == 49 and out["episodes_outside_bounds"] == 0
    assert len(out["proposals"]) == 10
    assert all(inside(p, out["bounds"]) for p in out["proposals"])
    bounds = {"biceps": [30, 60], "triceps": [10, 40]}
    narrow = ask(client, patient["id"], count=4, bounds=bounds).json()
    # biceps 20, 25 and triceps 45, 50 fall outside: 5 x 5 pairs lie inside, all 49 count
    assert narrow["episodes_recorded"] == 49 and narrow["episodes_outside_bounds"] == 24
    assert all(inside(p, bounds) for p in narrow["proposals"])
    assert inside(narrow["best_so_far"], bounds)
    # bounds that hold no recorded pair: no recommendation inside them yet, said so
    away = ask(client, patient["id"], bounds={"biceps": [55, 65], "triceps": [55, 65]})
    assert away.status_code == 422
    [err] = away.json()["errors"]
    assert err["column"] == "bounds" and "widen the bounds or record inside them" in err["message"]


@pytest.mark.parametrize(
    ("body", "column"),
    [
        ({"count": 0}, "count"),
        ({"count": 11}, "count"),
        ({"count": 2.5}, "count"),
        ({"task": "   "}, "task"),
        ({"task": ""}, "task"),
        ({"task": "=HYPERLINK(1)"}, "task"),
        ({"task": "vertical\u202e"}, "task"),
        ({"bounds": {"biceps": [40, 30], "triceps": [10, 65]}}, "biceps"),
        ({"bounds": {"biceps": [10, 101], "triceps": [10, 65]}}, "biceps"),
        ({"bounds": {"biceps": [10, 65]}}, "triceps"),
        ({"bounds": {"biceps": [10.5, 65], "triceps": [10, 65]}}, "biceps"),
        ({"seed": -1}, "seed"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_input_is_refused_naming_the_field_and_stores_nothing(
    client, patient, database, body, column
):
    before = table_counts(database)
    r = ask(client, patient["id"], **body)
    assert r.status_code == 422, r.text
    assert any(column in str(e.get("column") or e.get("message")) for e in r.json()["errors"]), (
        r.json()
    )
    assert table_counts(database) == before


def test_a_patient_the_caller_may_not_see_answers_like_a_missing_one(client, patient, client_as):
    other = client_as("clinician")  # did not create the patient, holds no grant
    hidden = ask(other, patient["id"])
    missing = ask(other, 999_999)
    assert hidden.status_code == missing.status_code == 404
    assert [e["code"] for e in hidden.json()["errors"]] == ["not_found"]
    assert str(patient["id"]) in hidden.json()["errors"][0]["message"]


def test_scope_is_recommendations_read_and_the_request_is_audited(
    client, patient, key_client, database
):
    from backend.db import AuditRow

    reader = key_client(["recommendations:read"])
    r = ask(reader, patient["id"], count=2)
    assert r.status_code == 200, r.text
    other = key_client(["patients:read", "models:write"])
    assert ask(other, patient["id"], count=2).status_code == 403
    with database.session() as s:
        rows = list(
            s.scalars(
                select(AuditRow).where(
                    AuditRow.path == f"/api/v1/patients/{patient['id']}/proposals"
                )
            )
        )
    assert [(e.status, e.outcome, e.patient_id) for e in rows] == [
        (200, "success", patient["id"]),
        (403, "denied", patient["id"]),
    ]
    assert rows[0].actor_type == "key"


def test_botorch_is_not_imported_at_start():
    code = (
        "import sys; from backend.app import create_app; "
        "from backend.settings import Settings; import tempfile, pathlib; "
        "d = pathlib.Path(tempfile.mkdtemp()); "
        "create_app(Settings(data_dir=d, env='test', _env_file=None)); "
        "print(sorted(m for m in ('botorch', 'gpytorch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stderr


def test_the_card_and_the_recommendations_page_give_one_answer(client, patient):
    upload_simulated(client, patient["id"], [(b, t) for b in (20, 40) for t in (20, 30, 40)])
    out = ask(client, patient["id"], count=2).json()  # default bounds and seed: as the page
    r = client.get(f"/api/v1/patients/{patient['id']}/recommendations", params={"task": TASK})
    assert r.status_code == 200, r.text
    [item] = r.json()["items"]
    best = out["best_so_far"]
    assert (item["biceps_threshold"], item["triceps_threshold"]) == (
        best["biceps_threshold"],
        best["triceps_threshold"],
    )
    assert item["score"] == pytest.approx(best["score"])
    assert item["confidence"] == pytest.approx(out["confidence"])
    assert out["messages"] == item["messages"]


def test_the_web_process_runs_torch_on_the_configured_threads(settings, database):
    """More intra-op threads than a shared machine's free cores made proposals 10x slower."""
    import torch

    from backend.app import create_app

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        create_app(settings.model_copy(update={"torch_threads": 1}), database)
        assert torch.get_num_threads() == 1
        create_app(settings.model_copy(update={"torch_threads": 3}), database)
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


def test_a_caller_computing_two_proposals_at_once_gets_a_429_with_retry_after(client, patient):
    """Proposals fit a surface and optimise a batch: one caller may not take both cores."""
    from backend.limits import HEAVY_PER_PRINCIPAL, heavy, running

    grid = [(b, t) for b in (20, 35) for t in (20, 35)]
    upload_simulated(client, patient["id"], grid)
    me = client.get("/api/v1/auth/me").json()
    actor = f"user:{me['id']}"
    with heavy(actor, "proposals"), heavy(actor, "proposals"):  # two already being computed
        assert running(actor, "proposals") == HEAVY_PER_PRINCIPAL
        r = ask(client, patient["id"], count=2, seed=3)
        assert r.status_code == 429, r.text
        assert int(r.headers["retry-after"]) > 0
        assert "at most 2 at once" in r.json()["errors"][0]["message"]
        with heavy("user:999", "proposals"):  # another caller is not held back
            pass
    assert running(actor, "proposals") == 0
    assert ask(client, patient["id"], count=2, seed=3).status_code == 200
