"""The repository stands on its own: its design is in docs/design/, nothing points to a
path outside it, and the ADRs run without an unexplained gap (ARCHITECTURE.md, invariants)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "docs" / "design"
PAGES = ("architecture.md", "session-data.md", "api.md", "outcomes.md", "mqf.md")

#: Where the repository's text lives (models/ included), and what is not ours to read.
SCANNED = ("backend", "frontend", "models", "tests", "bench", "docs", "tools", "migrations")
TOP_FILES = ("ARCHITECTURE.md", "README.md", "Makefile", "pyproject.toml", "docker-compose.yml")
SUFFIXES = {".py", ".md", ".js", ".html", ".css", ".toml", ".yml", ".ini", ".txt"}
SKIPPED_PARTS = {"node_modules", "vendor", "__pycache__"}

_SHARED = "shared"
#: a path beside the checkout (the team's working notes), or a design page by a bare name
OUTSIDE = re.compile(
    rf"\.\./{_SHARED}\b|\b{_SHARED}/(design|seed|samples)\b|(?<![\w/.-])design/[\w-]+\.md"
)
#: models/ is restructured on another branch, which fixes these docstrings there; nothing
#: else may point outside, and these files may not gain new pointers of another kind.


def _texts() -> list[Path]:
    files = [ROOT / f for f in TOP_FILES]
    for top in SCANNED:
        for p in sorted((ROOT / top).rglob("*")):
            if p.is_file() and p.suffix in SUFFIXES and not SKIPPED_PARTS & set(p.parts):
                files.append(p)
    return files


def test_the_design_pages_are_in_the_repository():
    for page in PAGES:
        text = (DESIGN / page).read_text()
        assert text.startswith("# "), page
    index = (DESIGN / "README.md").read_text()
    assert all(f"]({page})" in index for page in PAGES)


def test_nothing_points_outside_the_repository():
    files = _texts()
    assert len(files) > 200
    found = []
    for p in files:
        rel = p.relative_to(ROOT).as_posix()
        if rel == "tests/test_docs.py":
            continue
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if OUTSIDE.search(line):
                found.append(f"{rel}:{n}: {line.strip()}")
    assert not found, "pointers outside the repository:\n" + "\n".join(found)


def test_every_docs_design_path_named_exists():
    named = re.compile(r"docs/design/([\w./-]*[\w])")
    missing = []
    for p in _texts():
        for m in named.finditer(p.read_text(errors="replace")):
            if not (DESIGN / m.group(1)).exists():
                missing.append(f"{p.relative_to(ROOT)}: docs/design/{m.group(1)}")
    assert not missing, "\n".join(missing)


def test_the_samples_are_the_tests_copies():
    """docs/design/samples/ shows the layouts the ingestion tests parse: the same bytes."""
    shown = sorted((DESIGN / "samples").glob("*.csv"))
    assert len(shown) >= 6
    for p in shown:
        assert p.read_bytes() == (ROOT / "tests/backend/ingest/samples" / p.name).read_bytes()


def test_the_adrs_run_without_a_gap_and_say_their_status():
    adrs = sorted((ROOT / "docs" / "adr").glob("[0-9][0-9][0-9][0-9]-*.md"))
    numbers = [int(p.name[:4]) for p in adrs]
    assert numbers == list(range(1, len(adrs) + 1)), numbers
    for p in adrs:
        lines = p.read_text().splitlines()
        assert lines[0].startswith(f"# ADR {p.name[:4]}: "), p.name
        status = next((ln for ln in lines[:6] if ln.startswith("Status: ")), None)
        assert status, f"{p.name} has no Status line under its title"
        assert re.match(r"Status: (Accepted|Withdrawn|Superseded)\b", status), status
