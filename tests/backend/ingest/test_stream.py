"""The body parsed while it arrives (``backend.ingest.stream``) is an accelerator only:
ingestion's answer, accepted or refused, is the same with and without it, whatever the
file and however its pieces arrive; a cancelled stream leaves no thread behind."""

from __future__ import annotations

import dataclasses
import random
import threading

import numpy as np
import pytest

from backend.ingest import IngestError, UploadMeta, ingest
from backend.ingest import stream as stream_mod
from backend.ingest.stream import BodyStream, header_key

from .conftest import CORPUS, SAMPLES
from .test_corpus import CASES

HEADER = b"time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"


def _canonical(rows: int, seed: int = 0) -> bytes:
    """A canonical file, thresholds changing every 1000 rows (5 s episodes)."""
    rng = np.random.default_rng(seed)
    step = np.arange(rows) % 1000
    ep = np.arange(rows) // 1000
    lines = [
        f"{s * 0.005:.4f},{a:.1f},{b},{t},{20 + 5 * (e % 7)},{25 + 5 * (e // 7 % 7)}\n"
        for s, a, b, t, e in zip(
            step,
            60 + 50 * np.sin(step / 40.0),
            rng.integers(0, 90, rows),
            rng.integers(0, 90, rows),
            ep,
            strict=True,
        )
    ]
    return HEADER + "".join(lines).encode()


def _answer(data: bytes, meta: UploadMeta, stream: BodyStream | None = None) -> tuple:
    """Everything ingestion says about ``data``: the problems, or the result with every
    array's exact bytes."""
    try:
        r = ingest(data, meta, stream=stream)
    except IngestError as e:
        return ("refused", e.status, [p.as_dict() for p in e.problems])
    episodes = []
    for ep in r.episodes:
        d = {}
        for f in dataclasses.fields(ep):
            v = getattr(ep, f.name)
            if isinstance(v, np.ndarray):
                v = (v.dtype.str, v.tobytes())
            elif f.name == "channels":
                v = {k: (a.dtype.str, a.tobytes()) for k, a in v.items()}
            d[f.name] = v
        episodes.append(d)
    return ("accepted", r.format, r.sha256, r.size, [w.as_dict() for w in r.warnings], episodes)


def _pieces(data: bytes, rng: random.Random, most: int) -> list[bytes]:
    out, pos = [], 0
    while pos < len(data):
        k = rng.randint(1, most)
        out.append(data[pos : pos + k])
        pos += k
    return out


def _streamed(data: bytes, pieces: list[bytes], block_bytes: int) -> BodyStream:
    s = BodyStream(block_bytes=block_bytes)
    for p in pieces:
        s.feed(p)
    s.close()
    return s


def _same_with_and_without(
    data: bytes, meta: UploadMeta, *, most: int, block_bytes: int, seed: int = 0
) -> BodyStream:
    plain = _answer(data, meta)
    s = _streamed(data, _pieces(data, random.Random(seed), most), block_bytes)
    try:
        assert _answer(data, meta, s) == plain
    finally:
        s.cancel()
    return s


CORPUS_FILES = sorted(p.name for p in CORPUS.glob("*.csv"))
SAMPLE_FILES = sorted(p.name for p in SAMPLES.glob("*.csv"))


@pytest.mark.parametrize("name", CORPUS_FILES)
@pytest.mark.parametrize("on_bad_rows", ["strict", "skip"])
def test_malformed_corpus_same_answer_with_the_stream(name, on_bad_rows):
    meta = {"task": "vertical", **CASES[name][0]} if name in CASES else {"task": "vertical"}
    data = (CORPUS / name).read_bytes()
    for seed in range(3):  # pieces of 1-7 bytes, blocks of a few lines: every boundary
        _same_with_and_without(
            data,
            UploadMeta(**meta, min_episode_s=0.1, on_bad_rows=on_bad_rows),
            most=7,
            block_bytes=40 + 23 * seed,
            seed=seed,
        )


@pytest.mark.parametrize("name", SAMPLE_FILES)
def test_well_formed_samples_same_answer_with_the_stream(name):
    data = (SAMPLES / name).read_bytes()
    for seed in range(3):
        _same_with_and_without(
            data, UploadMeta(task="vertical"), most=7, block_bytes=40 + 23 * seed, seed=seed
        )


def test_the_stream_is_taken_for_a_canonical_file_in_many_small_pieces():
    data = _canonical(60_000)  # ~1.2 MB: some 300 blocks of 4 KiB
    s = _same_with_and_without(data, UploadMeta(task="vertical"), most=1500, block_bytes=4096)
    assert s.taken
    assert header_key(HEADER[:-1]) is not None


def _rows(n: int, start: int = 0) -> list[bytes]:
    return [f"{(start + i) * 0.05:.2f},30,22,25,20,25\n".encode() for i in range(n)]


# (file body after the header, why): damage where a block begins, ends or spans
EDGES = {
    # pandas takes a first row with one field too many as an index and shifts the others
    "long_row_opens_a_block_short_row_later": b"".join(
        _rows(40)
        + [b"2.00,30,22,25,20,25,7\n"]
        + _rows(40, 41)
        + [b"9.00,30,22,25\n"]
        + _rows(5, 90)
    ),
    "long_first_row_short_last_inside": b"0.00,30,22,25,20,25,7\n"
    + b"".join(_rows(60, 1) + [b"9.0,1,2,3,4\n"] + _rows(3, 70)),
    "blank_lines_at_block_starts": b"".join(
        r + (b"\n" if i % 9 == 0 else b"") for i, r in enumerate(_rows(80))
    ),
    "crlf_and_no_final_break": b"".join(r.replace(b"\n", b"\r\n") for r in _rows(80))[:-2],
    "trailing_blanks_line": b"".join(_rows(80)) + b"   ",
    "not_a_number_in_a_later_block": b"".join(_rows(60) + [b"3.0,x,22,25,20,25\n"] + _rows(30, 61)),
    "quote_in_a_later_block": b"".join(_rows(60) + [b'3.0,"30",22,25,20,25\n'] + _rows(30, 61)),
    "short_row_only": b"".join(_rows(50) + [b"2.5,30,22,25,20\n"] + _rows(30, 51)),
    "truncated_last_row": b"".join(_rows(80)) + b"4.0,30,2",
    "empty_time_cell": b"".join(_rows(50) + [b",30,22,25,20,25\n"] + _rows(30, 51)),
}


@pytest.mark.parametrize("name", sorted(EDGES))
@pytest.mark.parametrize("on_bad_rows", ["strict", "skip"])
def test_damage_at_block_boundaries_same_answer_with_the_stream(name, on_bad_rows):
    data = HEADER + EDGES[name]
    meta = UploadMeta(task="vertical", min_episode_s=0.5, on_bad_rows=on_bad_rows)
    for block_bytes in (1, 64, 100, 257, 1 << 20):
        _same_with_and_without(data, meta, most=50, block_bytes=block_bytes, seed=block_bytes)


def _parse_threads(monkeypatch) -> list[threading.Thread]:
    """Every thread the streams start (the real executor, its threads recorded)."""
    threads: list[threading.Thread] = []

    class Recorded(stream_mod.ThreadPoolExecutor):
        def submit(self, *a, **kw):  # noqa: ANN202 - the executor's own
            f = super().submit(*a, **kw)
            threads.extend(t for t in self._threads if t not in threads)
            return f

    monkeypatch.setattr(stream_mod, "ThreadPoolExecutor", Recorded)
    return threads


def test_cancel_mid_file_ends_the_thread(monkeypatch):
    threads = _parse_threads(monkeypatch)
    data = _canonical(40_000)
    s = BodyStream(block_bytes=8192)
    for p in _pieces(data[: len(data) // 2], random.Random(1), 4096):
        s.feed(p)
    assert threads  # it was parsing
    s.cancel()
    assert not any(t.is_alive() for t in threads)
    s.feed(data[len(data) // 2 :])  # after cancel: ignored
    s.close()
    assert s.columns(s.key, 40_000) is None  # type: ignore[arg-type]


def test_refused_uploads_leave_no_parse_thread(settings, database, monkeypatch):
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from tests.conftest import session_headers

    threads = _parse_threads(monkeypatch)
    data = _canonical(200_000)  # ~4.5 MB: two default blocks at least
    small = settings.model_copy(update={"max_upload_mb": 3})
    with TestClient(create_app(small, database), raise_server_exceptions=False) as c:
        c.headers.update(session_headers(database))
        pid = c.post("/api/v1/patients", json={"code": "STREAM"}).json()["id"]
        url = f"/api/v1/patients/{pid}/sessions"
        half = data[:2_900_000]
        half = half[: half.rfind(b"\n") + 1]
        bad = half[:-3] + b"999\n"  # triceps_threshold 999 in the last row: a 422
        for body, status in ((data, 413), (bad, 422), (half, 201), (half, 200)):
            n = len(threads)
            r = c.post(url, files={"file": ("s.csv", body, "text/csv")}, data={"task": "vertical"})
            assert r.status_code == status, r.text
            started = threads[n:]
            # the test client hands the body over in one piece: the 413 comes before the
            # stream sees any of it; the others were parsed (one block of the whole file)
            assert bool(started) == (status != 413), status
            assert not any(t.is_alive() for t in started), status


def test_a_file_the_stream_cannot_take_never_starts_it(monkeypatch):
    threads = _parse_threads(monkeypatch)
    for first in (b"\xef\xbb\xbf" + HEADER, b"time_s;angle_deg;x\n", b'"time_s",a\n', b"E\t1\t2\n"):
        s = _streamed(first + b"".join(_rows(20)), [first + b"".join(_rows(20))], 16)
        assert s.key is None and not threads, first
        s.cancel()
