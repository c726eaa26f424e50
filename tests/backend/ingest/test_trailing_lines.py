"""Lines after a file's last value (editors' and spreadsheets' endings): no rows, and no
more memory than the same file without them (ADR 0018)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from .conftest import codes, parse
from .test_features import body, canon

#: rows of the file whose peak is compared: enough that the parse, not the interpreter's
#: small objects, makes the peak (the full path held ~5x the fast one's before the fix)
ROWS = 60_000

TAILS = {
    "one empty line": b"\n",
    "three empty lines": b"\n\n\n",
    "whitespace": b"  \t\n",
    "a spreadsheet's empty row": b",,,,,\n",
    "empty rows without a final line break": b",,,,,\n,,,,,",
    "more delimiters than columns": b",,,,,,,,,\n",
}


def _peak(data: bytes) -> tuple[int, object]:
    """tracemalloc's peak (numpy's arrays are traced) while ``data`` is ingested."""
    tracemalloc.start()
    try:
        r = parse(data)
        return tracemalloc.get_traced_memory()[1], r
    finally:
        tracemalloc.stop()


def _same_episodes(a, b) -> None:
    assert len(a.episodes) == len(b.episodes)
    for x, y in zip(a.episodes, b.episodes, strict=True):
        assert x.pair == y.pair and x.first_row == y.first_row
        assert np.array_equal(x.angle_deg, y.angle_deg)
        assert np.array_equal(x.time_s, y.time_s)
    assert a.warnings == b.warnings


@pytest.mark.parametrize("crlf", [False, True], ids=["LF", "CRLF"])
def test_lines_after_the_last_value_cost_no_more_memory_than_the_file_without_them(crlf):
    plain = canon(body(ROWS)).encode()
    tails = dict(TAILS)
    if crlf:
        plain = plain.replace(b"\n", b"\r\n")
        tails = {k: v.replace(b"\n", b"\r\n") for k, v in TAILS.items()}
    base, ref = _peak(plain)
    for name, tail in tails.items():
        peak, r = _peak(plain + tail)
        # measured in this run against the file without them: 1.0x after, 4-5x before
        assert peak <= 1.2 * base, (name, peak / base)
        _same_episodes(r, ref)


def test_a_short_last_row_with_a_value_is_still_a_truncated_row_after_empty_lines():
    r = parse(canon(body(50), "2.6,30,10\n", "\n", ",,,,,\n"))
    assert [(w.code, w.row) for w in r.warnings] == [("truncated_row", 52)]
    assert r.episodes[0].samples == 50


def test_rows_without_values_inside_the_data_keep_their_errors():
    # an empty row before the last value is a sample with no values, refused as before
    assert "missing_value" in codes(canon(body(3), ",,,,,\n", body(3, t0=0.2)))
    # a row with a value and too many fields at the end is damaged, as before
    assert "field_count" in codes(canon(body(3), "0.2,30,10,20,20,25,9\n", "\n"))


def test_only_empty_rows_after_the_header_is_a_header_only_file():
    assert codes(canon(",,,,,\n", "\r\n", ",,,,,\n")) == ["header_only"]


@pytest.mark.parametrize(
    ("text", "delim", "end"),
    [
        (b"h\n1,2\n", ",", 6),
        (b"h\n1,2", ",", 5),
        (b"h\n1,2\r\n\r\n,,\n", ",", 7),
        (b"h\n1,2,,\n,,\n", ",", 8),  # the last row's own empty cells are kept
        (b"h\n1;2\n;;\n", ";", 6),
        (b"h\n1;2\n;;\n,\n", ";", 11),  # a comma is a value in a semicolon file
        (b"h\n ,\n", ",", 2),
        (b"h\n1 2\n  \n", " ", 6),
    ],
)
def test_data_end(text, delim, end):
    from backend.ingest.header import data_end

    assert data_end(text, 2, delim) == end


def test_data_end_reads_a_long_empty_tail_a_block_at_a_time():
    from backend.ingest.header import data_end

    text = b"h\n1,2\n" + b",\n" * 100_000
    assert data_end(text, 2, ",") == 6
    assert data_end(b"h\n" + b"\n" * 100_000, 2, ",") == 2
