"""Stored outcomes: computed at upload, read per episode and per pair, CSV, ratings, refresh."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from sqlalchemy import select, update

from backend.db import EpisodeRow, OutcomeRow, PatientRow
from backend.demo import write_format
from backend.outcomes import queries, service, store
from models import outcomes as om
from models.simulator import simulate_episodes
from tests.conftest import table_counts

PAIRS = [(20.0, 20.0), (20.0, 40.0), (40.0, 20.0)]


@pytest.fixture
def sim_file():
    eps = simulate_episodes("vertical", PAIRS, episodes_per_pair=3, duration_s=8.0, seed=5)
    return eps, write_format(eps, "canonical")


@pytest.fixture
def uploaded(client, patient, sim_file):
    eps, data = sim_file
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("sim.csv", data, "text/csv")},
        data={"task": "vertical"},
    )
    assert r.status_code == 201, r.text
    return r.json()


def _own(client, episode_id):
    s = client.get(f"/api/v1/episodes/{episode_id}/samples").json()
    return om.episode_outcomes(s["time_s"], s["angle_deg"], s["biceps_effort"], s["triceps_effort"])


def test_upload_stores_each_episodes_outcomes_and_every_episode_answer_carries_them(
    client, uploaded, database
):
    episodes = uploaded["episodes"]
    assert len(episodes) == 9
    assert table_counts(database)["episode_outcome"] == 9
    for e in episodes[:3]:
        got = e["outcomes"]
        want = _own(client, e["id"])
        assert got["outcomes_version"] == om.OUTCOMES_VERSION
        assert set(got["metrics"]) == set(om.METRIC_NAMES)
        assert got["metrics"] == pytest.approx(want.metrics)
        assert got["extension"] == pytest.approx(want.extension)
        assert got["metrics"]["movements_per_min"] > 0
    again = client.get(f"/api/v1/sessions/{uploaded['id']}").json()
    assert again["episodes"][0]["outcomes"] == episodes[0]["outcomes"]
    with database.session() as s:  # the per-movement table, columnar
        row = s.get(OutcomeRow, episodes[0]["id"])
        mv = row.movements
        assert set(mv) == set(om.MOVEMENT_COLUMNS)
        assert len(mv["start_s"]) == _own(client, episodes[0]["id"]).movement_count > 0


def test_outcomes_answer_per_pair_with_t_intervals(client, patient, uploaded):
    r = client.get(f"/api/v1/patients/{patient['id']}/outcomes", params={"task": "vertical"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["task"] == "vertical"
    assert [m["name"] for m in body["metrics"]] == list(om.METRIC_NAMES)
    assert {m["direction"] for m in body["metrics"]} == {"higher", "lower"}
    supports = {m["name"]: m["support"] for m in body["metrics"]}
    assert supports == {m.name: {"lower": m.support[0], "upper": m.support[1]} for m in om.METRICS}
    assert supports["rom_deg"]["lower"] == om.BRIEF_DEG and supports["sparc"]["lower"] is None
    pairs = {(p["biceps_threshold"], p["triceps_threshold"]): p for p in body["pairs"]}
    assert sorted(pairs) == PAIRS
    p = pairs[(20.0, 40.0)]
    assert p["episodes"] == 3 and p["rating"] == {"mean": None, "count": 0}
    mine = [e for e in uploaded["episodes"] if e["triceps_threshold"] == 40.0]
    vals = [e["outcomes"]["metrics"]["rom_deg"] for e in mine]
    rom = p["metrics"]["rom_deg"]
    assert rom["mean"] == pytest.approx(np.mean(vals))
    half = om.t975(2) * np.std(vals, ddof=1) / math.sqrt(3)
    # the t-interval within the metric's support
    assert rom["ci_low"] == pytest.approx(max(np.mean(vals) - half, om.BRIEF_DEG))
    assert rom["ci_high"] == pytest.approx(min(np.mean(vals) + half, om.MAX_SPAN_DEG))
    # every interval of every pair lies in its metric's support and holds its mean
    for q in body["pairs"]:
        for name, iv in q["metrics"].items():
            lo, hi = supports[name]["lower"], supports[name]["upper"]
            for x in [iv] + [iv[d] for d in om.DIRECTIONS if d in iv]:
                if x["ci_low"] is None:
                    continue
                assert x["ci_low"] <= x["mean"] <= x["ci_high"], (name, x)
                assert (lo is None or x["ci_low"] >= lo) and (hi is None or x["ci_high"] <= hi)
    flex = [e["outcomes"]["flexion"]["rom_deg"] for e in mine]
    assert rom["flexion"]["mean"] == pytest.approx(np.mean(flex))
    assert "flexion" not in p["metrics"]["range_deg"]  # a whole-episode metric


def test_each_pair_carries_its_score_under_the_patients_objective(
    client, patient, uploaded, database
):
    """The score is the task's one assessment of the pair: the objective applied to each
    episode's stored metrics, the surface fitted to those scores, the pair's expected score
    with its 95% interval; storing another objective changes it, and the CSV has it."""
    from backend.db import PatientRow
    from backend.recommendations.assessment import assess_task
    from backend.recommendations.evidence import load_evidence
    from models.objective import Objective

    base = f"/api/v1/patients/{patient['id']}/outcomes"

    def scores_by_pair(body):
        return {(p["biceps_threshold"], p["triceps_threshold"]): p["score"] for p in body["pairs"]}

    def expected(objective, pair):
        with database.session() as s:
            ev = load_evidence(
                s.get(PatientRow, patient["id"]), "vertical", db=s, objective=objective
            )
            want = assess_task(ev).score_at(pair).interval()
        mine = [
            e["outcomes"]["metrics"]
            for e in uploaded["episodes"]
            if (e["biceps_threshold"], e["triceps_threshold"]) == pair
        ]
        measured = om.interval(list(objective.scores(mine)))["mean"]
        assert want["ci_low"] - 0.5 < measured < want["ci_high"] + 0.5  # the data's own mean
        return want

    body = client.get(base, params={"task": "vertical"}).json()
    assert body["objective"]["preset"] == "balanced"
    got = scores_by_pair(body)
    for pair in PAIRS:
        want = expected(Objective.make(preset="balanced"), pair)
        assert got[pair] == pytest.approx(want)
        assert got[pair]["ci_low"] < got[pair]["mean"] < got[pair]["ci_high"]
    assert len({round(s["mean"], 6) for s in got.values()}) == 3  # the pairs differ

    r = client.put(
        f"/api/v1/patients/{patient['id']}/objective",
        json={"task": "vertical", "weights": {"range_deg": 1}},
    )
    assert r.status_code == 200, r.text
    body = client.get(base, params={"task": "vertical"}).json()
    assert body["objective"]["weights"] == {"range_deg": 1.0}
    custom = Objective.make(weights={"range_deg": 1})
    for pair, score in scores_by_pair(body).items():
        assert score == pytest.approx(expected(custom, pair))
        assert score != pytest.approx(got[pair])

    rows = list(
        csv.DictReader(
            io.StringIO(client.get(base, params={"task": "vertical", "format": "csv"}).text)
        )
    )
    first = body["pairs"][0]
    assert float(rows[0]["score.mean"]) == pytest.approx(first["score"]["mean"])


def test_outcomes_task_is_checked(client, patient, uploaded):
    r = client.get(f"/api/v1/patients/{patient['id']}/outcomes", params={"task": "horizontal"})
    assert r.status_code == 404 and "vertical" in r.text
    r = client.get(f"/api/v1/patients/{patient['id']}/outcomes", params={"format": "xml"})
    assert r.status_code == 422


def test_outcomes_csv_matches_the_json(client, patient, uploaded):
    base = f"/api/v1/patients/{patient['id']}/outcomes"
    body = client.get(base, params={"task": "vertical"}).json()
    r = client.get(base, params={"task": "vertical", "format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == len(body["pairs"]) == 3
    first = body["pairs"][0]
    assert float(rows[0]["rom_deg.mean"]) == pytest.approx(first["metrics"]["rom_deg"]["mean"])
    assert float(rows[0]["sparc.extension.ci_high"]) == pytest.approx(
        first["metrics"]["sparc"]["extension"]["ci_high"]
    )
    assert rows[0]["rating.count"] == "0" and rows[0]["rating.mean"] == ""
    assert rows[0]["task"] == "vertical" and "range_deg.flexion.mean" not in rows[0]


def test_ratings_of_episodes_and_pairs_are_stored_shown_and_kept_with_who(
    client, patient, uploaded, database
):
    ep = uploaded["episodes"][0]
    r = client.post(f"/api/v1/episodes/{ep['id']}/ratings", json={"rating": 4, "note": "good"})
    assert r.status_code == 201, r.text
    row = r.json()
    assert row["episode_id"] == ep["id"] and row["rating"] == 4 and row["note"] == "good"
    assert row["rated_by"].startswith("user:") and row["rated_by_name"] == "admin"
    assert row["created_at"] and row["task"] == "vertical"
    r = client.post(
        f"/api/v1/patients/{patient['id']}/ratings",
        json={"task": "vertical", "biceps_threshold": 20, "triceps_threshold": 20, "rating": 2},
    )
    assert r.status_code == 201, r.text
    assert r.json()["episode_id"] is None
    listed = client.get(f"/api/v1/patients/{patient['id']}/ratings").json()
    assert listed["total"] == 2 and [i["rating"] for i in listed["items"]] == [2, 4]
    body = client.get(f"/api/v1/patients/{patient['id']}/outcomes?task=vertical").json()
    pair = next(
        p for p in body["pairs"] if (p["biceps_threshold"], p["triceps_threshold"]) == (20, 20)
    )
    assert pair["rating"] == {"mean": 3.0, "count": 2}
    with database.session() as s:
        p = s.get(PatientRow, patient["id"])
        stored = queries.episode_outcomes_of(p, "vertical", db=s, trainable_only=False)
    by_id = {o.episode_id: o for o in stored}
    assert by_id[ep["id"]].ratings == (4.0, 2.0)  # its own, then its pair's
    other = next(
        o
        for o in stored
        if o.episode_id != ep["id"] and o.triceps_threshold == 20 and o.biceps_threshold == 20
    )
    assert other.ratings == (2.0,)
    assert all(o.ratings == () for o in stored if o.triceps_threshold == 40)


@pytest.mark.parametrize("bad", [0, 6, 2.5, "four", None, float("nan")])
def test_bad_ratings_get_422_and_store_nothing(client, patient, uploaded, database, bad):
    ep = uploaded["episodes"][0]
    before = table_counts(database)
    if isinstance(bad, float) and math.isnan(bad):
        r = client.post(
            f"/api/v1/episodes/{ep['id']}/ratings",
            content=b'{"rating": NaN}',
            headers={"Content-Type": "application/json"},
        )
    else:
        r = client.post(f"/api/v1/episodes/{ep['id']}/ratings", json={"rating": bad})
    assert r.status_code == 422, r.text
    assert "rating" in r.text
    r = client.post(
        f"/api/v1/patients/{patient['id']}/ratings",
        json={"task": "vertical", "biceps_threshold": 20, "triceps_threshold": 20, "rating": bad}
        if not (isinstance(bad, float) and math.isnan(bad))
        else {"task": "vertical", "biceps_threshold": 20, "triceps_threshold": 20, "rating": 9},
    )
    assert r.status_code == 422
    assert table_counts(database) == before


def test_ratings_of_what_was_not_recorded_or_not_visible_are_404(
    client, client_as, patient, uploaded, database
):
    before = table_counts(database)
    r = client.post(
        f"/api/v1/patients/{patient['id']}/ratings",
        json={"task": "vertical", "biceps_threshold": 25, "triceps_threshold": 20, "rating": 3},
    )
    assert r.status_code == 404 and "25/20" in r.text
    r = client.post(
        f"/api/v1/patients/{patient['id']}/ratings",
        json={"task": "horizontal", "biceps_threshold": 20, "triceps_threshold": 20, "rating": 3},
    )
    assert r.status_code == 404
    r = client.post("/api/v1/episodes/999999/ratings", json={"rating": 3})
    assert r.status_code == 404
    # a clinician who may not see this patient: its episodes do not exist for them
    other = client_as("clinician")
    ep = uploaded["episodes"][0]
    assert other.post(f"/api/v1/episodes/{ep['id']}/ratings", json={"rating": 3}).status_code == 404
    assert other.get(f"/api/v1/patients/{patient['id']}/outcomes").status_code == 404
    assert other.get(f"/api/v1/patients/{patient['id']}/ratings").status_code == 404
    assert table_counts(database) == before


def test_scopes_read_outcomes_and_ratings_with_sessions_read_rate_with_sessions_write(
    key_client, patient, uploaded
):
    pid = patient["id"]
    ep = uploaded["episodes"][0]["id"]
    reader = key_client(["sessions:read"])
    assert reader.get(f"/api/v1/patients/{pid}/outcomes?task=vertical").status_code == 200
    assert reader.get(f"/api/v1/patients/{pid}/ratings").status_code == 200
    assert reader.post(f"/api/v1/episodes/{ep}/ratings", json={"rating": 3}).status_code == 403
    writer = key_client(["sessions:write"])
    assert writer.post(f"/api/v1/episodes/{ep}/ratings", json={"rating": 3}).status_code == 201
    other = key_client(["patients:read"])
    assert other.get(f"/api/v1/patients/{pid}/outcomes?task=vertical").status_code == 403


def test_outcome_reads_are_audited(client, patient, uploaded, database):
    from backend.db import AuditRow

    client.get(f"/api/v1/patients/{patient['id']}/outcomes?task=vertical")
    with database.session() as s:
        entries = s.scalars(select(AuditRow).where(AuditRow.action == "get_outcomes")).all()
    assert entries and entries[-1].patient_id == patient["id"] and entries[-1].status == 200


def test_trainable_only_leaves_flagged_episodes_out(client, patient, uploaded, database):
    flagged = uploaded["episodes"][1]["id"]
    with database.session() as s:
        s.execute(update(EpisodeRow).where(EpisodeRow.id == flagged).values(flags=["short"]))
    with database.session() as s:
        p = s.get(PatientRow, patient["id"])
        ids = [o.episode_id for o in queries.episode_outcomes_of(p, "vertical", db=s)]
        every = [
            o.episode_id
            for o in queries.episode_outcomes_of(p, "vertical", db=s, trainable_only=False)
        ]
    assert flagged not in ids and flagged in every and len(every) == 9


def test_summary_reads_the_stored_range_and_sparc(client, patient, uploaded, database):
    """One definition, read from the stored table: change the stored value, the summary follows."""
    pair = [e["id"] for e in uploaded["episodes"] if e["triceps_threshold"] == 40.0]
    with database.session() as s:
        for i, ep_id in enumerate(pair):
            row = s.get(OutcomeRow, ep_id)
            row.metrics = {**row.metrics, "range_deg": 100.0 + i, "sparc": -3.0}
    body = client.get(f"/api/v1/patients/{patient['id']}/summary?task=vertical").json()
    p = next(p for p in body["pairs"] if p["triceps_threshold"] == 40.0)
    assert p["range_of_motion_deg"] == pytest.approx(101.0)
    assert p["smoothness_sparc"] == pytest.approx(-3.0)


def test_a_new_outcomes_version_recomputes_in_batches(client, uploaded, database, monkeypatch):
    ids = [e["id"] for e in uploaded["episodes"]]
    with database.session() as s:
        s.execute(
            update(OutcomeRow)
            .where(OutcomeRow.episode_id.in_(ids[:4]))
            .values(outcomes_version=om.OUTCOMES_VERSION - 1, metrics={"rom_deg": -1.0})
        )
        s.execute(OutcomeRow.__table__.delete().where(OutcomeRow.episode_id == ids[5]))
    with database.session() as s:
        assert queries.stale_episode_ids(db=s) == sorted([*ids[:4], ids[5]])
    seen = []
    n = service.refresh(database, batch=2, progress=lambda d, t: seen.append((d, t)))
    assert n == 5 and seen == [(2, 5), (4, 5), (5, 5)]
    with database.session() as s:
        assert queries.stale_episode_ids(db=s) == []
        for ep_id in (ids[0], ids[5]):
            row = s.get(OutcomeRow, ep_id)
            assert row.outcomes_version == om.OUTCOMES_VERSION
            assert row.metrics == pytest.approx(_own(client, ep_id).metrics)
    assert service.refresh(database) == 0


def test_fighting_channel_gives_fighting_share():
    from models.episode import Episode as DataEpisode

    t = np.arange(100) * 0.05
    fight = np.zeros(100)
    fight[:25] = 1.0
    e = DataEpisode("v", 20, 20, t, 40 + 20 * np.sin(t), np.full(100, 30.0), np.zeros(100))
    assert store.compute([e])[0].metrics["fighting_share"] is None
    e.channels["fighting"] = fight
    assert store.compute([e])[0].metrics["fighting_share"] == pytest.approx(0.25)


def test_cli_outcomes_text_and_json(client, patient, uploaded, settings, monkeypatch, capsys):
    import json

    from backend.cli import main
    from backend.settings import get_settings

    monkeypatch.setenv("EXOTUNE_DATA_DIR", str(settings.data_dir))
    monkeypatch.setenv("EXOTUNE_ENV", "test")
    get_settings.cache_clear()
    try:
        assert main(["outcomes", patient["code"], "--task", "vertical", "--json"]) == 0
        body = json.loads(capsys.readouterr().out)
        api = client.get(f"/api/v1/patients/{patient['id']}/outcomes?task=vertical").json()
        assert body == api
        assert main(["outcomes", patient["code"]]) == 0
        text = capsys.readouterr().out
        assert "task vertical: 3 pairs" in text and "20/40, gains 1/1: 3 episodes" in text
        assert "rom_deg" in text and "[" in text
        assert main(["outcomes", patient["code"], "--task", "nope"]) == 1
        assert "nope" in capsys.readouterr().err
    finally:
        get_settings.cache_clear()


def test_db_upgrade_recomputes_outdated_outcomes(uploaded, database, settings, monkeypatch):
    from backend.cli import main
    from backend.settings import get_settings

    ids = [e["id"] for e in uploaded["episodes"]]
    with database.session() as s:
        s.execute(
            update(OutcomeRow)
            .where(OutcomeRow.episode_id.in_(ids[:2]))
            .values(outcomes_version=0, metrics={})
        )
    monkeypatch.setenv("EXOTUNE_DATA_DIR", str(settings.data_dir))
    monkeypatch.setenv("EXOTUNE_ENV", "test")
    get_settings.cache_clear()
    try:
        assert main(["db", "upgrade"]) == 0
    finally:
        get_settings.cache_clear()
    with database.session() as s:
        rows = [s.get(OutcomeRow, i) for i in ids[:2]]
        assert all(r.outcomes_version == om.OUTCOMES_VERSION for r in rows)
        assert all(set(r.metrics) == set(om.METRIC_NAMES) for r in rows)
