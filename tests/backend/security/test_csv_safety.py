"""CSV formula injection and hostile labels: refused on the way in, neutralised on the way out."""

from __future__ import annotations

import csv
import io

import pytest
from sqlalchemy import update

from backend.db import EpisodeRow
from tests.backend.security.conftest import upload
from tests.conftest import SAMPLES, table_counts

FORMULAS = ["=cmd|' /C calc'!A0", "+1+1", "-2+3", "@SUM(A1:A9)"]
HOSTILE = ["a\x00b", "left\u202eright", "tab\there", "line\nbreak", "cr\rhere", "zw\u200bsp"]


@pytest.mark.parametrize("task", FORMULAS + HOSTILE)
def test_an_upload_with_a_formula_or_hostile_task_is_refused(client, patient, database, task):
    before = table_counts(database)
    r = upload(client, patient["id"], task=task)
    assert r.status_code == 422, r.text
    err = r.json()["errors"][0]
    assert err["column"] == "task" and "task" in err["message"]
    assert table_counts(database) == before


def _with_task_column(label: str) -> bytes:
    lines = (SAMPLES / "canonical-example.csv").read_text().splitlines()
    out = [lines[0] + ",task"] + [f'{line},"{label}"' for line in lines[1:]]
    return ("\n".join(out) + "\n").encode()


@pytest.mark.parametrize("label", ['=HYPERLINK("http://x")', "@cmd", "a\u202eb"])
def test_a_file_whose_task_column_holds_a_formula_is_refused(client, patient, database, label):
    before = table_counts(database)
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("t.csv", _with_task_column(label))},
    )
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["code"] == "invalid_task"
    assert table_counts(database) == before


@pytest.mark.parametrize("code", ["a\x00b", "P\u202e-1", "P\t1", "P\u2066x"])
def test_patient_codes_with_control_or_bidi_characters_are_refused(client, patient, code):
    r = client.post("/api/v1/patients", json={"code": code})
    assert r.status_code == 422, r.text
    r = client.patch(f"/api/v1/patients/{patient['id']}", json={"code": code})
    assert r.status_code == 422, r.text
    assert client.get(f"/api/v1/patients/{patient['id']}").json()["code"] == "P-TEST"


def test_an_applied_setting_with_a_formula_task_is_refused(client, patient):
    body = {"task": "=1+1", "biceps_threshold": 20, "triceps_threshold": 25, "source": "manual"}
    r = client.post(f"/api/v1/patients/{patient['id']}/applied", json=body)
    assert r.status_code == 422, r.text


def test_ordinary_labels_and_codes_are_accepted(client, patient):
    for code in ("P-002", "Ärztin 7", "患者-3", "a+b", "x@y"):
        assert client.post("/api/v1/patients", json={"code": code}).status_code == 201, code
    assert upload(client, patient["id"], task="reach-up 2").status_code == 201


def test_a_stored_formula_label_is_neutralised_in_the_export(client, stored, database):
    # a label stored before labels were checked
    with database.session() as s:
        s.execute(update(EpisodeRow).values(task="=cmd|' /C calc'!A0"))
    r = client.get(f"/api/v1/sessions/{stored['session']['id']}/export")
    assert r.status_code == 200
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert {row["task"] for row in rows} == {"'=cmd|' /C calc'!A0"}
    assert not any(line.startswith(("=", "+", "-", "@")) for line in r.text.splitlines())


@pytest.mark.parametrize(
    "text,safe",
    [
        ("=1+1", "'=1+1"),
        ("+1", "'+1"),
        ("-1", "'-1"),
        ("@x", "'@x"),
        ("\tx", "'\tx"),
        ("\rx", "'\rx"),
        ("vertical", "vertical"),
        ("a=b", "a=b"),
        ("", ""),
    ],
)
def test_the_cell_rule(text, safe):
    from backend.csvsafe import cell

    assert cell(text) == safe


def test_export_then_import_is_identical_and_negative_numbers_stay_numbers(client, patient):
    lines = (SAMPLES / "canonical-example.csv").read_text().splitlines()
    # an angle of -3 degrees (inside the slack below 0) and a label with a dash inside
    first = lines[1].split(",")
    first[1] = "-3"
    lines[1] = ",".join(first)
    data = ("\n".join(lines) + "\n").encode()
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("neg.csv", data)},
        data={"task": "reach-up"},
    )
    assert r.status_code == 201, r.text
    s1 = r.json()
    exported = client.get(f"/api/v1/sessions/{s1['id']}/export").content
    rows = list(csv.DictReader(io.StringIO(exported.decode())))
    assert float(rows[0]["angle_deg"]) == -3.0 and rows[0]["angle_deg"].startswith("-3")
    assert rows[0]["task"] == "reach-up"
    other = client.post("/api/v1/patients", json={"code": "P-COPY"}).json()
    r = client.post(
        f"/api/v1/patients/{other['id']}/sessions", files={"file": ("again.csv", exported)}
    )
    assert r.status_code == 201, r.text
    s2 = r.json()
    keys = ("task", "biceps_threshold", "triceps_threshold", "samples", "duration_s")
    assert [{k: e[k] for k in keys} for e in s2["episodes"]] == [
        {k: e[k] for k in keys} for e in s1["episodes"]
    ]
    for e1, e2 in zip(s1["episodes"], s2["episodes"], strict=True):
        a1 = client.get(f"/api/v1/episodes/{e1['id']}/samples").json()
        a2 = client.get(f"/api/v1/episodes/{e2['id']}/samples").json()
        assert a1 == a2
    assert client.get(f"/api/v1/sessions/{s2['id']}/export").content == exported


@pytest.mark.parametrize(
    "argv",
    [["P\tX", "--task", "vertical"], ["P-CLI", "--task", "=cmd"], ["P\u202e", "--task", "v"]],
)
def test_the_cli_refuses_hostile_codes_and_tasks(cli_env, capsys, argv):
    from backend import migrate
    from backend.cli import main
    from backend.db import Database

    cli_env.ensure_data_dir()
    migrate.upgrade(cli_env.database_url)
    code, *opts = argv
    rc = main(["import", code, str(SAMPLES / "canonical-example.csv"), *opts])
    err = capsys.readouterr().err
    assert rc == 1 and ("task" in err or "code" in err), err
    db = Database(cli_env.database_url)
    try:
        assert table_counts(db)["patient"] == 0 and table_counts(db)["session"] == 0
    finally:
        db.dispose()
