"""Uploads over REST in every format; bad files get every problem and store nothing."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from tests.backend.ingest.test_corpus import CASES, CORPUS
from tests.conftest import SAMPLES, session_headers, table_counts


def upload(client, patient_id, name, data, **form):
    return client.post(
        f"/api/v1/patients/{patient_id}/sessions",
        files={"file": (name, data, "text/csv")},
        data={k: str(v) for k, v in form.items()},
    )


@pytest.mark.parametrize(
    ("sample", "form", "pairs"),
    [
        ("canonical-example.csv", {"task": "vertical"}, [(20, 25), (25, 25)]),
        ("model-data-example.csv", {"task": "horizontal"}, [(40, 10), (40, 15)]),
        ("raw-stream-example.csv", {"task": "vertical"}, [(30, 25), (35, 25)]),
        ("model-data-whitespace-example.csv", {"task": "vertical"}, [(35, 25), (40, 25)]),
        ("raw-stream-whitespace-truncated-example.csv", {"task": "vertical"}, [(30, 20)]),
        ("annotated-lab-log-example.csv", {"task": "horizontal"}, [(30, 25)]),
    ],
)
def test_each_format_uploads_into_its_episodes(client, patient, sample, form, pairs):
    data = (SAMPLES / sample).read_bytes()
    r = upload(
        client, patient["id"], sample, data, **form, recorded_at="2026-03-01", device_side="left"
    )
    assert r.status_code == 201, r.text
    s = r.json()
    assert [(e["biceps_threshold"], e["triceps_threshold"]) for e in s["episodes"]] == pairs
    assert s["sha256"] == hashlib.sha256(data).hexdigest() and s["file_size"] == len(data)
    assert (
        s["recorded_at"] == "2026-03-01" and s["device_side"] == "left" and s["file_name"] == sample
    )
    assert all(e["task"] == form["task"] for e in s["episodes"])
    assert all("short" in e["flags"] for e in s["episodes"])  # the samples are sub-second
    assert any(w["code"] for w in s["warnings"])
    # the stored series come back as uploaded, from time 0
    ep = s["episodes"][0]
    samples = client.get(f"/api/v1/episodes/{ep['id']}/samples").json()
    assert samples["time_s"][0] == 0.0 and len(samples["angle_deg"]) == ep["samples"]
    # the raw bytes are kept exactly
    raw = client.get(f"/api/v1/sessions/{s['id']}/raw")
    assert raw.content == data
    listed = client.get(f"/api/v1/patients/{patient['id']}/sessions").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == s["id"]


def test_canonical_sample_values_survive_storage(client, patient):
    r = upload(
        client,
        patient["id"],
        "c.csv",
        (SAMPLES / "canonical-example.csv").read_bytes(),
        task="vertical",
    )
    ep = r.json()["episodes"][1]
    got = client.get(f"/api/v1/episodes/{ep['id']}/samples").json()
    assert got["angle_deg"] == [35, 36, 37, 38, 39]
    assert got["biceps_effort"] == [54, 44, 52, 44, 48]
    assert np.allclose(got["time_s"], [0, 0.05, 0.1, 0.15, 0.2])


def test_same_file_twice_is_a_duplicate_not_a_copy(client, patient):
    data = (SAMPLES / "canonical-example.csv").read_bytes()
    first = upload(client, patient["id"], "a.csv", data, task="vertical").json()
    r = upload(client, patient["id"], "renamed.csv", data, task="vertical")
    assert r.status_code == 200
    assert r.json()["duplicate"] is True and r.json()["session"]["id"] == first["id"]
    assert r.json()["same"] == "file"
    assert client.get(f"/api/v1/patients/{patient['id']}/sessions").json()["total"] == 1


#: one recording's columns, canonical names in file order, and the same under aliases
_COLUMNS = [
    "time_s",
    "angle_deg",
    "biceps_effort",
    "triceps_effort",
    "biceps_threshold",
    "triceps_threshold",
]
_ALIASES = dict(
    zip(_COLUMNS, ["Time", "angle", "Biceps", "triceps", "bi_th", "TRI_TH"], strict=True)
)


def _recording(n: int = 400) -> list[dict[str, float]]:
    """Two episodes (a threshold change half way), numbers with few digits."""
    half = n // 2
    return [
        {
            "time_s": round(0.05 * (i % half), 2),
            "angle_deg": 40 + (i % 37) * 0.5,
            "biceps_effort": float(10 + i % 50),
            "triceps_effort": float(5 + i % 30),
            "biceps_threshold": 20.0 if i < half else 30.0,
            "triceps_threshold": 25.0,
        }
        for i in range(n)
    ]


def _file(rows, *, sep=",", eol="\n", columns=_COLUMNS, names=None, cell="{:g}", quote=False):
    """``rows`` written as one session file: delimiter, line ends, column order and names,
    number format and quoting as asked."""
    q = '"' if quote else ""
    head = sep.join(q + (names or {}).get(c, c) + q for c in columns)
    lines = [head] + [sep.join(q + cell.format(r[c]) + q for c in columns) for r in rows]
    return (eol.join(lines) + eol).encode()


_SAME_RECORDING = {
    "semicolon": {"sep": ";"},
    "CRLF": {"eol": "\r\n"},
    "reordered columns": {"columns": [*_COLUMNS[4:], *_COLUMNS[:4][::-1]]},
    "aliases": {"names": _ALIASES},
    "1.50 for 1.5": {"cell": "{:.3f}"},
    "quoted cells, tabs": {"quote": True, "sep": "\t"},
}


def test_the_same_recording_in_another_file_is_a_duplicate_that_stores_nothing(
    client, patient, database
):
    """Delimiter, line ends, column order, aliases, number format, quotes: the same episodes,
    so the same recording (ADR 0018); the answer names the session that has it."""
    rows = _recording()
    first = upload(client, patient["id"], "a.csv", _file(rows), task="vertical")
    assert first.status_code == 201, first.text
    assert len(first.json()["episodes"]) == 2
    before = table_counts(database)
    for name, how in _SAME_RECORDING.items():
        data = _file(rows, **how)
        assert data != _file(rows)
        r = upload(client, patient["id"], f"{name}.csv", data, task="vertical")
        assert r.status_code == 200, (name, r.text)
        body = r.json()
        assert body["duplicate"] is True and body["same"] == "recording", name
        assert body["session"]["id"] == first.json()["id"], name
        assert table_counts(database) == before, name
    again = upload(client, patient["id"], "a-again.csv", _file(rows), task="vertical")
    assert again.status_code == 200 and again.json()["same"] == "file"
    assert table_counts(database) == before


def test_european_semicolon_file_with_decimal_commas_is_the_same_recording(client, patient):
    rows = _recording()
    first = upload(client, patient["id"], "a.csv", _file(rows), task="vertical").json()
    euro = _file(rows, sep=";", cell="{:.2f}").replace(b".", b",")
    r = upload(client, patient["id"], "euro.csv", euro, task="vertical")
    assert r.status_code == 200 and r.json()["session"]["id"] == first["id"]


@pytest.mark.parametrize(
    ("what", "change"),
    [
        ("one angle sample", ("angle_deg", 0.5)),
        ("one time stamp", ("time_s", 0.01)),
        ("one effort sample", ("triceps_effort", 1.0)),
    ],
)
def test_a_recording_with_one_sample_changed_is_not_a_duplicate(client, patient, what, change):
    rows = _recording()
    first = upload(client, patient["id"], "a.csv", _file(rows, sep=";"), task="vertical")
    column, delta = change
    rows[123][column] += delta
    r = upload(client, patient["id"], "b.csv", _file(rows), task="vertical")
    assert r.status_code == 201, (what, r.text)
    assert r.json()["id"] != first.json()["id"]
    assert client.get(f"/api/v1/patients/{patient['id']}/sessions").json()["total"] == 2


def test_another_patient_may_have_the_same_recording(client, patient):
    rows = _recording()
    upload(client, patient["id"], "a.csv", _file(rows), task="vertical")
    other = client.post("/api/v1/patients", json={"code": "P-OTHER"}).json()
    r = upload(client, other["id"], "a.csv", _file(rows, sep=";"), task="vertical")
    assert r.status_code == 201, r.text


def test_export_reimports_to_identical_episodes(client, patient):
    data = (SAMPLES / "model-data-example.csv").read_bytes()
    s = upload(client, patient["id"], "m.csv", data, task="horizontal").json()
    exported = client.get(f"/api/v1/sessions/{s['id']}/export")
    assert exported.status_code == 200 and exported.headers["content-type"].startswith("text/csv")
    other = client.post("/api/v1/patients", json={"code": "P-OTHER"}).json()
    s2 = upload(client, other["id"], "export.csv", exported.content).json()
    for a, b in zip(s["episodes"], s2["episodes"], strict=True):
        assert (a["biceps_threshold"], a["triceps_threshold"], a["samples"], a["task"]) == (
            b["biceps_threshold"],
            b["triceps_threshold"],
            b["samples"],
            b["task"],
        )
        sa = client.get(f"/api/v1/episodes/{a['id']}/samples").json()
        sb = client.get(f"/api/v1/episodes/{b['id']}/samples").json()
        assert sa == sb


def test_delete_session_removes_everything_it_stored(client, patient, database):
    before = table_counts(database)
    s = upload(
        client,
        patient["id"],
        "c.csv",
        (SAMPLES / "canonical-example.csv").read_bytes(),
        task="vertical",
    ).json()
    assert client.delete(f"/api/v1/sessions/{s['id']}").status_code == 204
    assert table_counts(database) == before
    assert client.get(f"/api/v1/sessions/{s['id']}").status_code == 404


def test_deleting_a_patient_cascades(client, patient, database):
    upload(
        client,
        patient["id"],
        "c.csv",
        (SAMPLES / "canonical-example.csv").read_bytes(),
        task="vertical",
    )
    assert client.delete(f"/api/v1/patients/{patient['id']}").status_code == 204
    assert all(n == 0 for n in table_counts(database).values())


@pytest.mark.parametrize("name", sorted(n for n, case in CASES.items() if case[1] == 422))
def test_malformed_files_get_422_naming_rows_and_store_nothing(client, patient, database, name):
    meta, _status, expected, _count = CASES[name]
    form = {k: v for k, v in {"task": "vertical", **meta}.items() if v is not None}
    before = table_counts(database)
    r = upload(client, patient["id"], name, (CORPUS / name).read_bytes(), **form)
    assert r.status_code == 422, r.text
    body = r.json()
    got = [(e["code"], e.get("row"), e.get("column")) for e in body["errors"]]
    for e in expected:
        assert e in got, f"{name}: expected {e}, got {got}"
    assert body["request_id"] == r.headers["x-request-id"]
    assert table_counts(database) == before


def test_no_thresholds_anywhere_asks_for_the_pair(client, patient, database):
    data = b"time_s,angle_deg,biceps_effort,triceps_effort\n" + b"".join(
        f"{i * 0.05:.2f},{30 + i % 5},{20 + i % 7},{10 + i % 3}\n".encode() for i in range(100)
    )
    before = table_counts(database)
    r = upload(client, patient["id"], "nopair.csv", data, task="vertical")
    assert r.status_code == 422 and table_counts(database) == before
    assert "threshold" in r.json()["errors"][0]["message"]
    r = upload(
        client,
        patient["id"],
        "nopair.csv",
        data,
        task="vertical",
        biceps_threshold=30,
        triceps_threshold=25,
    )
    assert r.status_code == 201
    assert [(e["biceps_threshold"], e["triceps_threshold"]) for e in r.json()["episodes"]] == [
        (30, 25)
    ]


def test_form_fields_are_validated(client, patient):
    data = (SAMPLES / "canonical-example.csv").read_bytes()
    r = upload(
        client,
        patient["id"],
        "c.csv",
        data,
        task="vertical",
        device_side="up",
        biceps_threshold=120,
        recorded_at="yesterday",
    )
    assert r.status_code == 422
    assert {"device_side", "biceps_threshold", "recorded_at"} <= {
        e["column"] for e in r.json()["errors"]
    }
    assert upload(client, 999, "c.csv", data, task="vertical").status_code == 404


def test_upload_over_the_limit_is_413_and_stores_nothing(settings, database):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    small = settings.model_copy(update={"max_upload_mb": 0.1})
    with TestClient(create_app(small, database)) as c:
        c.headers.update(session_headers(database))
        pid = c.post("/api/v1/patients", json={"code": "BIG"}).json()["id"]
        before = table_counts(database)
        row = b"0.05,30,20,10,30,25\n"
        data = (
            b"time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"
            + row * 20000
        )
        r = upload(c, pid, "big.csv", data, task="vertical")
        assert r.status_code == 413
        assert r.json()["errors"][0]["code"] == "too_large"
        assert table_counts(database) == before


# --- lab-log variants, damaged rows, limits, request ids ------------------------------------


def test_channels_survive_storage_and_the_export_round_trip(client, patient):
    data = (SAMPLES / "annotated-lab-log-example.csv").read_bytes()
    s = upload(client, patient["id"], "lab_H.csv", data, task="horizontal").json()
    exported = client.get(f"/api/v1/sessions/{s['id']}/export")
    assert exported.status_code == 200
    lines = exported.text.splitlines()
    assert lines[0].endswith(",daq_0,daq_1,intention,fighting,tuning_needed")
    assert lines[2].endswith(",-2.741401593,-3.017235517,bicep,False,False")  # START skipped
    assert lines[-1].endswith(",no,True,False")
    # the exported file re-imports to the same samples and channels (another patient)
    other = client.post("/api/v1/patients", json={"code": "P-EXPORT"}).json()
    again = upload(client, other["id"], "again.csv", exported.content, task="horizontal")
    assert again.status_code == 201, again.text
    assert (
        client.get(f"/api/v1/sessions/{again.json()['id']}/export").text.splitlines()[1:]
        == lines[1:]
    )


def test_on_bad_rows_skip_through_the_form(client, patient, database):
    head = "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"
    rows = [f"{0.05 * i:.2f},30,20,10,20,25" for i in range(300)]
    rows[100] = "5.00.328327314,30,20,10,20,25"
    data = (head + "\n".join(rows) + "\n").encode()
    strict = upload(client, patient["id"], "d.csv", data, task="vertical")
    assert strict.status_code == 422
    assert [(e["code"], e["row"]) for e in strict.json()["errors"]] == [("not_numeric", 102)]
    r = upload(client, patient["id"], "d.csv", data, task="vertical", on_bad_rows="skip")
    assert r.status_code == 201, r.text
    s = r.json()
    assert sum(e["samples"] for e in s["episodes"]) == 299
    assert {"not_numeric", "bad_rows_skipped"} <= {w["code"] for w in s["warnings"]}
    bad = upload(client, patient["id"], "d.csv", data, task="vertical", on_bad_rows="maybe")
    assert bad.status_code == 422 and bad.json()["errors"][0]["column"] == "on_bad_rows"


def test_a_200_kb_quoted_field_is_a_422_naming_the_row(client, patient, database):
    before = table_counts(database)
    head = b"time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"
    data = head + b"0,30,20,10,20,25\n" + b'0.05,30,"' + b"x" * 200_000 + b'",10,20,25\n'
    r = upload(client, patient["id"], "q.csv", data, task="vertical")
    assert r.status_code == 422, r.text
    assert [(e["code"], e.get("row")) for e in r.json()["errors"]] == [("line_too_long", 3)]
    assert table_counts(database) == before


@pytest.mark.parametrize("size", [2_000, 200_000])
def test_a_file_with_carriage_returns_only_is_a_422_saying_so(client, patient, database, size):
    """An old-Mac (CR-only) file reads as one line: a small one is refused by ingestion, a
    large one by the line bound while it streams in; both say why, and nothing is stored."""
    before = table_counts(database)
    head = b"time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\r"
    rows = b"".join(b"%.2f,30,20,10,20,25\r" % (0.05 * i) for i in range(size // 18))
    r = upload(client, patient["id"], "mac.csv", head + rows, task="vertical")
    assert r.status_code == 422, r.text
    (err,) = r.json()["errors"]
    assert err["code"] == "cr_line_endings" and "carriage return" in err["message"]
    assert table_counts(database) == before


def test_an_unhandled_error_carries_the_request_id_that_is_logged(
    client, patient, monkeypatch, caplog
):
    from backend import sessions

    def broken(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(sessions, "import_session", broken)
    data = (SAMPLES / "canonical-example.csv").read_bytes()
    with caplog.at_level("ERROR", logger="exotune"):
        r = upload(client, patient["id"], "c.csv", data, task="vertical")
    assert r.status_code == 500
    rid = r.json()["request_id"]
    assert rid != "-" and r.headers["x-request-id"] == rid
    assert rid in r.json()["errors"][0]["message"] and "boom" not in r.text
    assert any(rid in rec.getMessage() for rec in caplog.records)


def test_an_upload_without_a_file_or_not_multipart_is_422(client, patient, database):
    before = table_counts(database)
    url = f"/api/v1/patients/{patient['id']}/sessions"
    no_file = client.post(
        url, data={"task": "vertical"}, files={"other": ("x", b"1", "text/plain")}
    )
    assert no_file.status_code == 422 and no_file.json()["errors"][0]["column"] == "file"
    as_json = client.post(url, json={"task": "vertical"})
    assert as_json.status_code == 422 and "multipart" in as_json.json()["errors"][0]["message"]
    assert table_counts(database) == before


def test_a_sessions_downloads_are_named_typed_and_the_raw_one_carries_its_digest(client, patient):
    """The export and the raw file (``api.responses.download``): name, type, digest header."""
    data = (SAMPLES / "canonical-example.csv").read_bytes()
    s = upload(client, patient["id"], "c.csv", data, task="vertical").json()
    raw = client.get(f"/api/v1/sessions/{s['id']}/raw")
    assert raw.headers["content-type"] == "application/octet-stream"
    assert raw.headers["content-disposition"] == (
        f'attachment; filename="session-{s["id"]}-raw.csv"; '
        f"filename*=UTF-8''session-{s['id']}-raw.csv"
    )
    assert raw.headers["x-content-sha256"] == s["sha256"] == hashlib.sha256(raw.content).hexdigest()
    exported = client.get(f"/api/v1/sessions/{s['id']}/export")
    assert exported.headers["content-type"] == "text/csv; charset=utf-8"
    assert exported.headers["content-disposition"] == (
        f"attachment; filename=\"session-{s['id']}.csv\"; filename*=UTF-8''session-{s['id']}.csv"
    )
    assert "x-content-sha256" not in exported.headers
