"""The fitting report: PDF rendered to PNG with poppler, the HTML page, errors, scope, audit, CSV."""

from __future__ import annotations

import csv
import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.backend.report_fixtures import (
    APPLIED,
    APPLIED_NOTES,
    FILE_NAME,
    PATIENT_NOTES,
    SESSION_NOTES,
    World,
    upload,
    world_fixture,
)

world = pytest.fixture(scope="module")(world_fixture)


@pytest.fixture
def poppler() -> None:
    """pdftoppm, pdftotext, pdfinfo (Debian's poppler-utils): skipped locally, failed under CI."""
    from tests.conftest import missing_service

    missing = [t for t in ("pdftoppm", "pdftotext", "pdfinfo") if not shutil.which(t)]
    if missing:
        missing_service(f"poppler-utils ({', '.join(missing)})")


needs_poppler = pytest.mark.usefixtures("poppler")
VIRIDIS_ENDS = ((0x44, 0x01, 0x54), (0xFD, 0xE7, 0x25))  # lowest and highest heatmap cell


def pdf_pages(data: bytes, tmp: Path) -> list[str]:
    path = tmp / "report.pdf"
    path.write_bytes(data)
    info = subprocess.run(["pdfinfo", str(path)], capture_output=True, text=True, check=True)
    n = int(re.search(r"^Pages:\s+(\d+)", info.stdout, re.M).group(1))
    return [
        subprocess.run(
            ["pdftotext", "-layout", "-f", str(i), "-l", str(i), str(path), "-"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for i in range(1, n + 1)
    ]


def page_png(data: bytes, tmp: Path, page: int):  # noqa: ANN201
    from PIL import Image

    path = tmp / "report.pdf"
    path.write_bytes(data)
    subprocess.run(
        [
            "pdftoppm",
            "-png",
            "-r",
            "60",
            "-f",
            str(page),
            "-l",
            str(page),
            str(path),
            str(tmp / "p"),
        ],
        check=True,
    )
    (png,) = sorted(tmp.glob("p-*.png"))
    img = Image.open(png).convert("RGB")
    png.unlink()
    return img


def colour_pixels(img, rgb: tuple[int, int, int], tol: int = 12) -> int:  # noqa: ANN001
    import numpy as np

    px = np.asarray(img, dtype=int)
    return int(np.all(np.abs(px - np.array(rgb)) <= tol, axis=-1).sum())


@needs_poppler
def test_pdf_has_one_page_per_task_with_the_recommendation_and_the_heatmap(
    world: World, tmp_path: Path
) -> None:
    t = world.trained
    r = world.client.get(f"/api/v1/patients/{t.patient_id}/report")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/pdf"
    assert r.content.startswith(b"%PDF")
    pages = pdf_pages(r.content, tmp_path)
    assert len(pages) == 2  # horizontal, vertical: one page each
    horizontal, vertical = pages
    rec = t.recommendation
    assert "task vertical" in vertical and "task horizontal" in horizontal
    assert (
        f"Recommended: biceps {rec['biceps_threshold']:g}, triceps {rec['triceps_threshold']:g}"
        in vertical
    )
    assert f"Confidence {rec['confidence']:.0%}" in vertical
    # the horizontal task has no model, and a recommendation all the same (from its data)
    (hrec,) = world.client.get(
        f"/api/v1/patients/{t.patient_id}/recommendations", params={"task": "horizontal"}
    ).json()["items"]
    assert hrec["model_id"] is None
    assert (
        f"Recommended: biceps {hrec['biceps_threshold']:g}, triceps {hrec['triceps_threshold']:g}"
        in horizontal
    )
    assert f"Patient {t.code}" in vertical
    # Against the applied pair, which was never recorded: the nearest recorded pair stands in.
    assert f"Last applied: biceps {APPLIED[0]:g}, triceps {APPLIED[1]:g}" in vertical
    assert "by admin (manual)" in vertical and "user:" not in vertical
    assert f"{APPLIED[0]:g}/{APPLIED[1]:g} was never recorded" in vertical
    assert "Mean biceps effort" in vertical and "Change" in vertical
    assert "Elbow angle, mean and 95% band" in vertical
    assert "not recorded: nearest" in vertical  # the applied pair's trace is its nearest one's
    assert f"Model {t.model_id} (scope vertical" in vertical
    with world.database.session() as s:
        from backend.db import ModelRow

        sha = s.get(ModelRow, t.model_id).dataset["sha256"]
    assert sha in vertical.replace("\n", "")
    assert "exotune 0.1.0" in vertical and "2026-03-01" in vertical
    # No direct identifiers: the report shows the code, never a file name or the patient's
    # notes; of what was typed only the session notes, under their heading (ADR 0024).
    text = "".join(pages)
    for secret in (FILE_NAME, "jane-doe", PATIENT_NOTES, APPLIED_NOTES):
        assert secret not in text
    assert text.count("Jane") == 1 and SESSION_NOTES in " ".join(vertical.split())
    # The heatmap is drawn on each page: its lowest and highest cells are viridis' two ends.
    for page in (1, 2):
        img = page_png(r.content, tmp_path, page)
        for rgb in VIRIDIS_ENDS:
            assert colour_pixels(img, rgb) > 50, (page, rgb)


@needs_poppler
def test_one_task_gives_one_page(world: World, tmp_path: Path) -> None:
    r = world.client.get(f"/api/v1/patients/{world.trained.patient_id}/report?task=vertical")
    assert r.status_code == 200, r.text
    pages = pdf_pages(r.content, tmp_path)
    assert len(pages) == 1 and "task vertical" in pages[0]


def test_html_report_is_the_same_page_under_the_csp(world: World) -> None:
    t = world.trained
    r = world.client.get(f"/api/v1/patients/{t.patient_id}/report?format=html&task=vertical")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/html")
    csp = r.headers["content-security-policy"]
    assert (
        "script-src 'self'" in csp
        and "'unsafe-inline'" not in csp.split("script-src")[1].split(";")[0]
    )
    body = r.text
    assert "<script" not in body.lower() and " on" + "click=" not in body.lower()
    rec = t.recommendation
    assert (
        f"Recommended: biceps {rec['biceps_threshold']:g}, triceps {rec['triceps_threshold']:g}"
        in body
    )
    assert body.count("<svg ") == 2 and 'data-testid="heatmap"' in body
    assert "@media print" in body and "break-after: page" in body
    assert 'href="?format=pdf&amp;task=vertical"' in body
    assert "by admin (manual)" in body or ">admin<" in body
    for secret in (FILE_NAME, PATIENT_NOTES, APPLIED_NOTES):
        assert secret not in body


def test_unknown_task_and_format_answer_the_error_shape(world: World) -> None:
    pid = world.trained.patient_id
    r = world.client.get(f"/api/v1/patients/{pid}/report?task=nope")
    assert r.status_code == 404
    (err,) = r.json()["errors"]
    assert err["column"] == "task" and "'nope'" in err["message"] and "vertical" in err["message"]
    r = world.client.get(f"/api/v1/patients/{pid}/report?format=docx")
    assert r.status_code == 422
    assert any(e.get("column") == "format" or "format" in str(e) for e in r.json()["errors"])
    assert world.client.get("/api/v1/patients/999999/report").status_code == 404


@needs_poppler
def test_a_patient_without_a_model_or_sessions_still_gets_a_report(
    world: World, tmp_path: Path
) -> None:
    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-NOMODEL"}).json()["id"]
    r = c.get(f"/api/v1/patients/{pid}/report")
    assert r.status_code == 200, r.text
    (page,) = pdf_pages(r.content, tmp_path)
    assert "No sessions yet" in page and "P-NOMODEL" in page
    upload(c, pid, "reach", 5, "reach.csv")
    r = c.get(f"/api/v1/patients/{pid}/report")
    (page,) = pdf_pages(r.content, tmp_path)
    # sessions without a model: the recommendation comes from the data, no model needed
    assert "Recommended: biceps" in page and "task reach" in page
    r = c.get(f"/api/v1/patients/{pid}/report?format=html")
    assert "Recommended: biceps" in r.text and "No recommendation yet" not in r.text


def test_the_report_needs_recommendations_read_and_is_audited(world: World) -> None:
    from sqlalchemy import select

    from backend.db import AuditRow

    pid = world.trained.patient_id
    for path in (f"/api/v1/patients/{pid}/report", f"/api/v1/patients/{pid}/fhir"):
        with world.key_client(["patients:read", "sessions:read", "models:read"]) as c:
            r = c.get(path)
            assert r.status_code == 403, r.text
            assert "recommendations:read" in r.json()["errors"][0]["message"]
        with world.key_client(["recommendations:read"]) as c:
            with world.database.session() as s:
                before = s.scalar(select(AuditRow.id).order_by(AuditRow.id.desc()).limit(1))
            assert c.get(path).status_code == 200
            with world.database.session() as s:
                (e,) = s.scalars(select(AuditRow).where(AuditRow.id > before)).all()
            action = "get_report" if path.endswith("report") else "get_fhir"
            assert (e.action, e.patient_id, e.patient_code, e.outcome, e.actor_type) == (
                action,
                pid,
                world.trained.code,
                "success",
                "key",
            )


def test_summary_csv_is_one_row_per_pair(world: World) -> None:
    pid = world.trained.patient_id
    json_pairs = world.client.get(f"/api/v1/patients/{pid}/summary?task=vertical").json()["pairs"]
    r = world.client.get(f"/api/v1/patients/{pid}/summary?task=vertical&format=csv")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == len(json_pairs) == 9
    assert {row["task"] for row in rows} == {"vertical"}
    for row, pair in zip(rows, json_pairs, strict=True):
        assert float(row["biceps_threshold"]) == pair["biceps_threshold"]
        assert float(row["smoothness_sparc"]) == pytest.approx(pair["smoothness_sparc"])
        assert float(row["smoothness_sparc"]) < 0  # a negative number is not neutralised


def test_summary_csv_neutralises_a_formula_in_a_task_label(world: World) -> None:
    from sqlalchemy import update

    from backend.db import EpisodeRow

    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-CSV"}).json()["id"]
    upload(c, pid, "vertical", 3, "x.csv")
    # Such a label is refused on the way in (backend.labels); one stored before that
    # rule still leaves the CSV neutralised.
    with world.database.session() as s:
        s.execute(
            update(EpisodeRow).where(EpisodeRow.patient_id == pid).values(task="=HYPERLINK(1)")
        )
    r = c.get(f"/api/v1/patients/{pid}/summary", params={"task": "=HYPERLINK(1)", "format": "csv"})
    assert r.status_code == 200, r.text
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[1][0] == "'=HYPERLINK(1)"


@pytest.mark.parametrize(
    ("value", "cell"),
    [
        ("=1+1", "'=1+1"),
        ("+1", "'+1"),
        ("-2", "'-2"),
        ("@SUM(A1)", "'@SUM(A1)"),
        ("\tx", "'\tx"),
        ("\rx", "'\rx"),
        ("vertical", "vertical"),
        (-3.5, -3.5),
        (None, ""),
        (float("nan"), ""),
    ],
)
def test_safe_cell(value, cell) -> None:  # noqa: ANN001
    from backend.report.tables import safe_cell

    assert safe_cell(value) == cell


def test_csv_flattens_intervals() -> None:
    from backend.report.tables import to_csv

    text = to_csv(
        [{"biceps_threshold": 20, "rom_deg": {"mean": 40.0, "ci_low": 35.5, "ci_high": 44.5}}],
        {"task": "vertical"},
    )
    rows = list(csv.reader(io.StringIO(text)))
    assert rows == [
        ["task", "biceps_threshold", "rom_deg.mean", "rom_deg.ci_low", "rom_deg.ci_high"],
        ["vertical", "20", "40.0", "35.5", "44.5"],
    ]


def test_metrics_are_read_generically_with_their_intervals() -> None:
    """A later source (outcome metrics) appears without code changes: numbers, intervals, names."""
    from backend.report import content
    from backend.report.collect import Value, evidence_of, flags_of, metric_definitions

    rows = [
        {
            "biceps_threshold": 20,
            "triceps_threshold": 25,
            "episodes": 4,
            "rom_deg": {"mean": 40.0, "ci_low": 35.5, "ci_high": 44.5, "flexion": {"mean": 1}},
            "biceps_mean": 12.0,
            "label": "not a metric",
        }
    ]
    (ev,) = evidence_of(rows)
    assert ev.pair == (20.0, 25.0) and ev.episodes == 4
    assert ev.metrics == {"rom_deg": Value(40.0, 35.5, 44.5), "biceps_mean": Value(12.0)}
    infos = metric_definitions(rows)
    assert [i.name for i in infos] == ["biceps_mean", "rom_deg"]  # known first, then new ones
    assert infos[1].label == "Rom deg"
    assert content.fmt_value(ev.metrics["rom_deg"], infos[1]) == "40.00 [35.50, 44.50]"
    rec = {"flags": ["flat", {"code": "edge", "message": "record beyond 50"}]}
    assert flags_of(rec) == ["flat", "edge - record beyond 50"]
    assert flags_of({}) == []
