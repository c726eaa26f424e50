"""The report for the record (issue 24): the patient's device over REST, and the report and
FHIR export carrying the clinician, the device, the gains, the session notes, the settings
to set at home with their confirmation, and a signature line."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.backend.report_fixtures import (
    APPLIED,
    APPLIED_NOTES,
    FILE_NAME,
    PATIENT_NOTES,
    SESSION_NOTES,
    World,
    world_fixture,
)
from tests.backend.test_fhir import by_type, validate
from tests.backend.test_report import needs_poppler, page_png, pdf_pages, poppler  # noqa: F401

world = pytest.fixture(scope="module")(world_fixture)
SERIAL = "MP2-0042/B"
PREFERENCE_NOTE = "smoother when lifting the cup"


def flat(text: str) -> str:
    """pdftotext's lines joined: a sentence the layout wrapped reads as one again."""
    return " ".join(text.split())


@pytest.fixture(scope="module")
def fitted(world: World) -> World:
    """The world's patient with its device entered."""
    r = world.client.patch(
        f"/api/v1/patients/{world.trained.patient_id}",
        json={"device_side": "left", "device_serial": SERIAL},
    )
    assert r.status_code == 200, r.text
    pid = world.trained.patient_id
    pairs = recorded_pairs(world, pid, "vertical")
    for better, worse, same, note in (
        (pairs[0], pairs[1], False, PREFERENCE_NOTE),
        (pairs[1], pairs[2], True, None),
    ):
        r = world.client.post(
            f"/api/v1/patients/{pid}/preferences",
            json={"task": "vertical", "better": list(better), "worse": list(worse), "same": same}
            | ({"note": note} if note else {}),
        )
        assert r.status_code == 201, r.text
    return world


def recorded_pairs(world: World, pid: int, task: str) -> list[tuple[float, float]]:
    r = world.client.get(f"/api/v1/patients/{pid}/outcomes", params={"task": task})
    assert r.status_code == 200, r.text
    return sorted({(p["biceps_threshold"], p["triceps_threshold"]) for p in r.json()["pairs"]})


def recommendation_preferences(world: World, pid: int) -> list[dict]:
    r = world.client.get(f"/api/v1/patients/{pid}/preferences", params={"task": "vertical"})
    assert r.status_code == 200, r.text
    return r.json()["items"]


def recommendation(world: World, pid: int, task: str) -> dict:
    (rec,) = world.client.get(
        f"/api/v1/patients/{pid}/recommendations", params={"task": task}
    ).json()["items"]
    return rec


# --- the device over REST -----------------------------------------------------------------------


def test_the_device_is_entered_cleared_and_refused_by_field(world: World) -> None:
    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-DEVICE"}).json()["id"]
    got = c.get(f"/api/v1/patients/{pid}").json()
    assert (got["device_side"], got["device_serial"]) == (None, None)
    r = c.patch(f"/api/v1/patients/{pid}", json={"device_side": "right", "device_serial": SERIAL})
    assert r.status_code == 200, r.text
    assert (r.json()["device_side"], r.json()["device_serial"]) == ("right", SERIAL)
    # only the fields sent change
    r = c.patch(f"/api/v1/patients/{pid}", json={"notes": "n"})
    assert (r.json()["device_side"], r.json()["device_serial"]) == ("right", SERIAL)
    for serial, words in (
        ("", "must not be blank"),
        ("   ", "must not be blank"),
        ("X" * 41, "at most 40 characters; this one 41"),
        ("MP2\n0042", "contains U+000A"),
        ("MP2_0042", "contains U+005F LOW LINE"),
        ("-MP2", "begin and end with a letter or digit"),
        ("MP2 ", "begin and end with a letter or digit"),
    ):
        # a valid side beside a bad serial: refused whole, nothing written
        r = c.patch(
            f"/api/v1/patients/{pid}", json={"device_side": "left", "device_serial": serial}
        )
        assert r.status_code == 422, serial
        (err,) = r.json()["errors"]
        assert err["column"] == "device_serial" and words in err["message"], (serial, err)
    r = c.patch(f"/api/v1/patients/{pid}", json={"device_side": "middle", "device_serial": 7})
    assert r.status_code == 422
    assert {e["column"] for e in r.json()["errors"]} == {"device_side", "device_serial"}
    got = c.get(f"/api/v1/patients/{pid}").json()
    assert (got["device_side"], got["device_serial"]) == ("right", SERIAL)
    r = c.patch(f"/api/v1/patients/{pid}", json={"device_side": None, "device_serial": None})
    assert (r.json()["device_side"], r.json()["device_serial"]) == (None, None)


def test_the_schema_states_the_device_rules(world: World) -> None:
    from backend.labels import SERIAL_PATTERN

    schemas = world.client.get("/api/v1/openapi.json").json()["components"]["schemas"]
    props = schemas["PatientUpdate"]["properties"]
    (serial,) = [s for s in props["device_serial"]["anyOf"] if s.get("type") == "string"]
    assert (serial["minLength"], serial["maxLength"], serial["pattern"]) == (1, 40, SERIAL_PATTERN)
    (side,) = [s for s in props["device_side"]["anyOf"] if s.get("type") == "string"]
    assert side["enum"] == ["left", "right"]
    assert "device_serial" in schemas["PatientOut"]["properties"]


# --- the report ---------------------------------------------------------------------------------


@needs_poppler
def test_the_pdf_carries_the_record_and_ends_on_the_signature(
    fitted: World, tmp_path: Path
) -> None:
    t = fitted.trained
    r = fitted.client.get(f"/api/v1/patients/{t.patient_id}/report")
    assert r.status_code == 200, r.text
    horizontal, vertical = (flat(p) for p in pdf_pages(r.content, tmp_path))
    for page in (horizontal, vertical):
        assert "Prepared by admin (signed in to exotune)." in page
        assert f"Device: MyoPro 2, fitted to the left arm, serial number {SERIAL}." in page
        assert "Settings to set at home" in page
        assert "Gains (B/T)" in page
    # the gains the files recorded, per session and at the recommended pair
    with fitted.database.session() as s:
        from sqlalchemy import select

        from backend.db import EpisodeRow

        gains = set(
            s.execute(
                select(EpisodeRow.biceps_gain, EpisodeRow.triceps_gain).where(
                    EpisodeRow.patient_id == t.patient_id, EpisodeRow.task == "vertical"
                )
            ).all()
        )
    assert len(gains) == 1 and None not in next(iter(gains))
    (bg, tg) = next(iter(gains))
    assert f"Gains as recorded at this pair: biceps {bg:g}, triceps {tg:g}." in vertical
    # the settings at home: the pair and its confirmation, in the recommendation's own words
    rec = recommendation(fitted, t.patient_id, "vertical")
    conf = rec["confirmation"]
    assert conf["status"] == "confirmed" and conf["episodes"] >= conf["needed"]
    head = f"Biceps threshold {rec['biceps_threshold']:g} · triceps threshold {rec['triceps_threshold']:g}"
    assert head in vertical
    message = conf["message"][0].upper() + conf["message"][1:] + "."
    assert (
        message.startswith("Set biceps") and f"recorded in {conf['episodes']} episodes" in message
    )
    assert (
        message in vertical and "Until then" not in vertical and "To confirm first" not in vertical
    )
    # a column is headed by its own pair, and by the pair measured when it was never recorded
    # (the page's header cells: the PDF's wrap within their cells)
    near = rec["current"]["measured_at"]
    header = f"Last applied {APPLIED[0]:g}/{APPLIED[1]:g} (measured at {near[0]:g}/{near[1]:g})"
    html = fitted.client.get(f"/api/v1/patients/{t.patient_id}/report?format=html").text
    assert f'<th scope="col">{header}</th>' in html
    # the session notes (typed for the record); never the file name or the patient's notes
    assert "Session notes" in vertical and SESSION_NOTES in vertical
    assert "Session notes" not in horizontal  # that session was uploaded without notes
    # what the patient felt, newest first, with the note and who recorded it
    (p_same, p_better) = recommendation_preferences(fitted, t.patient_id)
    assert "What the patient felt" in vertical and "What the patient felt" not in horizontal
    said_same = (
        f"biceps {p_same['better'][0]:g} / triceps {p_same['better'][1]:g} and "
        f"biceps {p_same['worse'][0]:g} / triceps {p_same['worse'][1]:g} felt about the same; "
        "recorded by admin."
    )
    said_better = (
        f"biceps {p_better['better'][0]:g} / triceps {p_better['better'][1]:g} felt better than "
        f"biceps {p_better['worse'][0]:g} / triceps {p_better['worse'][1]:g} "
        f"({PREFERENCE_NOTE}); recorded by admin."
    )
    assert said_same in vertical and said_better in vertical
    assert vertical.index(said_same) < vertical.index(said_better)
    assert said_better in html and 'data-testid="preferences"' in html
    for secret in (FILE_NAME, PATIENT_NOTES, APPLIED_NOTES):
        assert secret not in vertical + horizontal
    # the words a clinician reads, the method's names kept to "How this was chosen"
    chosen = vertical.index("How this was chosen")
    for jargon in ("surrogate", "qLogNEI", "p_within_delta", "Gaussian process"):
        assert jargon not in vertical[:chosen], jargon
    # the signature and date line ends the report: on its last page only, after the rest
    assert "Signature:" not in horizontal
    assert vertical.index("Clinician: admin Signature: Date:") > vertical.index("Provenance")

    # drawn: rules (unbroken dark runs across a tenth of the page) in each page's lowest
    # fifth: the signature's on the last page, none on the first, which ends on its text
    def bottom_rules(page: int) -> int:
        import numpy as np

        px = np.asarray(page_png(r.content, tmp_path, page).convert("L"), dtype=int)
        dark = px[int(0.8 * px.shape[0]) :] < 90
        longest = []
        for row in dark:
            edges = np.flatnonzero(np.diff(np.r_[0, row.astype(int), 0]))
            runs = edges[1::2] - edges[::2]
            longest.append(int(runs.max()) if runs.size else 0)
        return sum(run > 0.1 * px.shape[1] for run in longest)

    assert bottom_rules(2) > 0 and bottom_rules(1) == 0


#: Every other pair of the 3 x 3 grid recorded twice: with this simulated patient (seed 1) the
#: fitted surface's best is a pair between them that was never recorded.
CHECKER = [(20, 20), (20, 40), (30, 30), (40, 20), (40, 40)]


@needs_poppler
def test_an_unconfirmed_pair_says_to_record_it_first(world: World, tmp_path: Path) -> None:
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-UNRECORDED"}).json()["id"]
    # seed 1: a recording whose best estimate is a pair never recorded (seed 2 before ADR 0030)
    eps = simulate_episodes(["vertical"], CHECKER, episodes_per_pair=2, duration_s=8.0, seed=1)
    r = c.post(
        f"/api/v1/patients/{pid}/sessions",
        files={"file": ("checker.csv", to_canonical_csv(eps), "text/csv")},
        data={"task": "vertical", "device_side": "right"},
    )
    assert r.status_code == 201, r.text
    rec = recommendation(world, pid, "vertical")
    conf = rec["confirmation"]
    assert (conf["status"], conf["episodes"]) == ("to_confirm", 0), (
        "the premise: this design's best estimate is a pair never recorded"
    )
    r = c.get(f"/api/v1/patients/{pid}/report")
    (page,) = (flat(p) for p in pdf_pages(r.content, tmp_path))
    message = conf["message"][0].upper() + conf["message"][1:] + "."
    pair = f"biceps {rec['biceps_threshold']:g} / triceps {rec['triceps_threshold']:g}"
    assert message.startswith(f"To confirm: record {pair} twice (never recorded yet)")
    head = (
        f"To confirm first: biceps threshold {rec['biceps_threshold']:g} · triceps threshold "
        f"{rec['triceps_threshold']:g}"
    )
    assert head in page
    assert message in page and "Set biceps" not in page
    # the metrics column of the recommended pair says which recorded pair it shows (the
    # page's header cells: the PDF's wrap within their cells)
    near = rec["support"]["nearest_recorded"]
    header = (
        f"Recommended {rec['biceps_threshold']:g}/{rec['triceps_threshold']:g} (measured at "
        f"{near[0]:g}/{near[1]:g})"
    )
    html = c.get(f"/api/v1/patients/{pid}/report?format=html").text
    assert f'<th scope="col">{header}</th>' in html
    best = conf["best_recorded"]
    assert (best["biceps_threshold"], best["triceps_threshold"]) in CHECKER
    until = (
        f"Until then, the best recorded pair is biceps {best['biceps_threshold']:g} / "
        f"triceps {best['triceps_threshold']:g} ({best['episodes']} episodes)."
    )
    assert until in page
    # no gains line: nothing was recorded at the pair
    assert "Gains as recorded at this pair" not in page
    # the side from the recording, said to be so; no serial yet
    assert (
        "Device: MyoPro 2, fitted to the right arm (as the recordings say; not entered on the "
        "patient page), serial number not recorded." in page
    )
    assert "Session notes" not in page and "Clinician: admin Signature: Date:" in page
    # the same words on the HTML page, in its one box
    from html import escape

    html = c.get(f"/api/v1/patients/{pid}/report?format=html").text
    assert html.count('data-testid="home"') == 1 and 'data-testid="signature"' in html
    home = html[
        html.index('data-testid="home"') : html.index("</div>", html.index('data-testid="home"'))
    ]
    assert escape(message) in home and escape(until) in home


def test_a_session_on_the_other_side_and_a_long_note_are_said_so(world: World) -> None:
    from backend.report.content import NOTE_CHARS
    from tests.backend.report_fixtures import upload

    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-SIDES"}).json()["id"]
    long_note = "Brace slipped twice; refitted the forearm cuff. " * 12 + "THE END"
    session = upload(c, pid, "vertical", 4, "s.csv", device_side="right", notes=long_note)
    assert c.patch(f"/api/v1/patients/{pid}", json={"device_side": "left"}).status_code == 200
    body = c.get(f"/api/v1/patients/{pid}/report?format=html").text
    assert "fitted to the left arm, serial number not recorded." in body
    assert (
        f"Session #{session['id']} of this task was recorded on the right side, not the left "
        "arm the device is fitted to."
    ) in body
    (line,) = re.findall(rf"Session #{session['id']}, [0-9-]+: ([^<]*)</p>", body)
    assert line.endswith("… (the whole note is in exotune)") and "THE END" not in line
    assert NOTE_CHARS - 2 <= len(line) - len(" (the whole note is in exotune)") <= NOTE_CHARS


def test_the_html_page_carries_the_same_record(fitted: World) -> None:
    from html import escape

    t = fitted.trained
    body = fitted.client.get(f"/api/v1/patients/{t.patient_id}/report?format=html").text
    assert body.count('data-testid="home"') == 2 and body.count('data-testid="signature"') == 1
    assert body.rindex('data-testid="signature"') > body.rindex('<section class="page"')
    assert escape(f"serial number {SERIAL}.") in body
    assert "Prepared by admin (signed in to exotune)." in body
    assert escape(SESSION_NOTES) in body and escape(PATIENT_NOTES) not in body
    assert FILE_NAME not in body


def test_a_tool_is_not_named_as_the_clinician(fitted: World) -> None:
    pid = fitted.trained.patient_id
    with fitted.key_client(["recommendations:read"]) as c:
        body = c.get(f"/api/v1/patients/{pid}/report?format=html").text
        bundle = c.get(f"/api/v1/patients/{pid}/fhir").json()
    assert "Prepared through API key report test tool, not by a signed-in clinician." in body
    assert "Clinician:</div>" in body  # the line is left for the clinician who signs
    assert by_type(bundle, "Practitioner") == []
    assert all("performer" not in r for r in by_type(bundle, "DeviceRequest"))


# --- FHIR -----------------------------------------------------------------------------------------


def test_fhir_carries_the_serial_the_clinician_and_the_confirmation(fitted: World) -> None:
    t = fitted.trained
    r = fitted.client.get(f"/api/v1/patients/{t.patient_id}/fhir")
    assert r.status_code == 200, r.text
    bundle = r.json()
    validate(bundle)
    (myopro,) = [d for d in by_type(bundle, "Device") if d["deviceName"][0]["name"] == "MyoPro 2"]
    assert myopro["serialNumber"] == SERIAL
    (who,) = by_type(bundle, "Practitioner")
    assert who["name"] == [{"text": "admin"}]
    assert who["identifier"] == [{"system": "urn:exotune:user-name", "value": "admin"}]
    url = next(
        e["fullUrl"]
        for e in bundle["entry"]
        if e["resource"] is not None and e["resource"]["resourceType"] == "Practitioner"
    )
    requests = by_type(bundle, "DeviceRequest")
    assert len(requests) == 2 and all(q["performer"] == {"reference": url} for q in requests)
    for q in requests:
        task = next(
            p["valueCodeableConcept"]["text"]
            for p in q["parameter"]
            if p["code"]["coding"][0]["code"] == "task"
        )
        conf = recommendation(fitted, t.patient_id, task)["confirmation"]
        (param,) = [p for p in q["parameter"] if p["code"]["coding"][0]["code"] == "confirmation"]
        assert param["valueCodeableConcept"]["coding"][0]["code"] == conf["status"]
        assert param["valueCodeableConcept"]["text"] == conf["message"]
    assert not re.search(r"Jane|Doe", r.text)
    # what the patient felt: one survey Observation a preference, newest first
    said = [
        o
        for o in by_type(bundle, "Observation")
        if o["code"]["coding"][0]["code"] == "pair-preference"
    ]
    (p_same, p_better) = recommendation_preferences(fitted, t.patient_id)
    assert [o["valueCodeableConcept"]["coding"][0]["code"] for o in said] == ["same", "better"]
    for o, p in zip(said, (p_same, p_better), strict=True):
        assert o["category"][0]["coding"][0]["code"] == "survey"
        comps = {c["code"]["coding"][0]["code"]: c for c in o["component"]}
        assert comps["task"]["valueString"] == "vertical"
        for role in ("better", "worse"):
            got = [
                comps[f"preference.{role}.{m}-threshold"]["valueQuantity"]["value"]
                for m in ("biceps", "triceps")
            ]
            assert got == p[role]
    assert PREFERENCE_NOTE not in r.text  # typed notes are never exported
