"""The fitting report in every script: a CJK patient code, Cyrillic and Arabic task labels.

The PDF's text is read back with poppler's ``pdftotext`` and its fonts listed with
``pdffonts``: every font embedded, no character without a glyph. The downloads'
``Content-Disposition`` keeps the name readable (RFC 6266 / 5987) with an ASCII fallback.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import unicodedata
from pathlib import Path
from urllib.parse import unquote

import pytest

from tests.backend.report_fixtures import upload

CODE = "患者-测试-001"
CYRILLIC = "подъём руки"
ARABIC = "رفع الذراع"
#: session notes (in the report since ADR 0024) in a CJK and a right-to-left script
NOTE_CJK = "疲れていた"
NOTE_ARABIC = "المريض متعب"
#: pdftotext marks a right-to-left run with embedding controls
_BIDI_CONTROLS = dict.fromkeys(map(ord, "\u202a\u202b\u202c\u202d\u202e\u200e\u200f"))


@pytest.fixture
def poppler() -> None:
    """pdftotext, pdffonts (Debian's poppler-utils): skipped locally, failed under CI."""
    from tests.conftest import missing_service

    missing = [t for t in ("pdftotext", "pdffonts") if not shutil.which(t)]
    if missing:
        missing_service(f"poppler-utils ({', '.join(missing)})")


@pytest.fixture
def scripts_patient(client) -> int:
    r = client.post("/api/v1/patients", json={"code": CODE})
    assert r.status_code == 201, r.text
    pid = r.json()["id"]
    upload(client, pid, CYRILLIC, 1, "cyrillic.csv", notes=NOTE_CJK)
    upload(client, pid, ARABIC, 2, "arabic.csv", notes=NOTE_ARABIC)
    return pid


def _text(pdf: Path) -> str:
    """pdftotext's text, in NFKC (Arabic presentation forms back to letters), bidi marks out."""
    out = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True, check=True)
    return unicodedata.normalize("NFKC", out.stdout).translate(_BIDI_CONTROLS)


def _fonts(pdf: Path) -> list[dict[str, str]]:
    out = subprocess.run(["pdffonts", str(pdf)], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    head = lines[0]
    cols = {name: head.index(name) for name in ("type", "emb", "uni")}
    return [
        {
            "name": line[: cols["type"]].strip(),
            "emb": line[cols["emb"] : cols["emb"] + 3].strip(),
            "uni": line[cols["uni"] : cols["uni"] + 3].strip(),
        }
        for line in lines[2:]
    ]


@pytest.mark.usefixtures("poppler")
def test_the_pdf_prints_every_script_with_embedded_fonts(client, scripts_patient, tmp_path):
    r = client.get(f"/api/v1/patients/{scripts_patient}/report")
    assert r.status_code == 200, r.text
    pdf = tmp_path / "report.pdf"
    pdf.write_bytes(r.content)
    text = _text(pdf)
    assert f"Patient {CODE}" in text
    assert CYRILLIC in text
    assert ARABIC in text  # joined and reordered for display, read back in logical order
    assert NOTE_CJK in text and NOTE_ARABIC in text
    assert "■" not in text and "\ufffd" not in text
    fonts = _fonts(pdf)
    assert {f["name"].split("+")[-1] for f in fonts} >= {"DejaVuSans", "DroidSansFallback"}
    assert all(f["emb"] == "yes" and f["uni"] == "yes" for f in fonts), fonts


def test_every_character_of_the_report_has_a_glyph() -> None:
    from backend.report import fonts

    assert fonts.missing(CODE + CYRILLIC + ARABIC + "P-Α Ωμέγα · ± ≤ ≥ – — → ✓ ° …") == []
    pieces = fonts.runs(CODE)
    assert pieces == [
        (fonts.CJK, "患者"),
        (fonts.FONT, "-"),
        (fonts.CJK, "测试"),
        (fonts.FONT, "-001"),
    ]
    assert fonts.missing("\U0001f9ea") == ["\U0001f9ea"]  # an emoji neither font has


def test_the_pdf_file_name_stays_readable_with_an_ascii_fallback(client, scripts_patient):
    r = client.get(f"/api/v1/patients/{scripts_patient}/report")
    cd = r.headers["content-disposition"]
    assert cd.startswith("inline; ")
    fallback = re.search(r'filename="([^"]*)"', cd).group(1)
    assert fallback == "exotune-report-_-_-001.pdf" and fallback.isascii()
    utf8 = re.search(r"filename\*=UTF-8''(\S+)", cd).group(1)
    assert utf8.isascii() and unquote(utf8) == f"exotune-report-{CODE}.pdf"


def test_csv_downloads_use_the_same_header(client, scripts_patient):
    r = client.get(
        f"/api/v1/patients/{scripts_patient}/summary", params={"task": CYRILLIC, "format": "csv"}
    )
    assert r.status_code == 200, r.text
    cd = r.headers["content-disposition"]
    assert cd.startswith('attachment; filename="summary-_.csv"; ')
    assert unquote(re.search(r"filename\*=UTF-8''(\S+)", cd).group(1)) == f"summary-{CYRILLIC}.csv"
    assert CYRILLIC in r.content.decode("utf-8")


def test_the_html_report_declares_utf8_and_shows_the_same_text(client, scripts_patient):
    from backend.report import fonts

    r = client.get(f"/api/v1/patients/{scripts_patient}/report", params={"format": "html"})
    assert r.status_code == 200
    assert r.headers["content-type"] == "text/html; charset=utf-8"
    page = r.content.decode("utf-8")
    assert '<meta charset="utf-8">' in page
    assert f"Patient {CODE} · task {CYRILLIC}" in page
    assert f"Patient {CODE} · task \u2068{ARABIC}\u2069" in page  # isolated (UAX #9)
    assert f'data-task="{ARABIC}"' in page
    # the fonts are served to the page: a browser without CJK fonts shows the code too
    urls = re.findall(r"@font-face \{ font-family: '([^']+)'; src: url\('([^']+)'\)", page)
    assert {family for family, _ in urls} == {"exotune sans", "exotune CJK"}
    for _, url in urls:
        font = client.get(url)
        assert font.status_code == 200 and font.headers["content-type"] == "font/ttf"
        assert font.content == (fonts.DIR / url.rsplit("/", 1)[1]).read_bytes()
    assert "unicode-range: U+2E80-33FF" in page  # fetched only for a page with CJK
    assert client.get("/api/v1/report/fonts/secret.ttf").status_code == 422


def test_content_disposition_strips_what_no_file_name_may_hold() -> None:
    from backend.api.responses import content_disposition

    cd = content_disposition('../a\\b"c\x7f Ámé', "csv")
    assert cd.startswith("attachment; filename=\"_a_b_c__Ame.csv\"; filename*=UTF-8''")
    assert unquote(cd.split("''", 1)[1]) == "_a_b_c_ Ámé.csv"
    assert content_disposition("", "bin") == (
        "attachment; filename=\"download.bin\"; filename*=UTF-8''download.bin"
    )
