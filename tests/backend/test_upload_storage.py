"""How an upload is stored cheaply: the raw bytes written in pieces, WAL checkpoints off the
request, outcomes in batches and their JSON from arrays, the line bound on network reads;
and once: a recording's digest, unique per patient, also under concurrent uploads.

Each fast path is checked against the plain computation it replaces.
"""

from __future__ import annotations

import hashlib
import random

import numpy as np
import orjson
import pytest
from sqlalchemy import delete, select

from backend import migrate, patients, sessions
from backend.db import (
    Database,
    EpisodeRow,
    EpisodeSeriesRow,
    OutcomeRow,
    PatientRow,
    SessionFileRow,
    SessionRow,
    decode_array,
    insert_session_file,
)
from backend.ingest import IngestError, UploadMeta, ingest
from backend.ingest.text import LineBounds, StreamBounds
from backend.ingest.writers import to_canonical_csv
from backend.outcomes import store as outcome_store
from backend.schemas import SessionOut
from models import episode_outcomes
from models import outcomes as om
from models.episode import Episode
from models.simulator import simulate_episodes


def _episodes(n_pairs: int = 3, per_pair: int = 4, seconds: float = 20.0) -> list[Episode]:
    pairs = [(20.0 + 5 * i, 25.0) for i in range(n_pairs)]
    return list(
        simulate_episodes("vertical", pairs, episodes_per_pair=per_pair, duration_s=seconds, seed=3)
    )


def _import(db: Database, data: bytes, code: str = "P1") -> int:
    with db.session() as s:
        p = PatientRow(code=code)
        s.add(p)
        s.flush()
        session, duplicate = sessions.import_session(
            p, "f.csv", data, UploadMeta(task="vertical"), db=s
        )
        assert not duplicate
        return session.id


@pytest.fixture
def canonical() -> bytes:
    return to_canonical_csv(_episodes())


def test_raw_file_written_in_pieces_comes_back_exactly(database):
    # longer than one piece of the blob interface, and not a multiple of it
    data = b"time_s,angle_deg,biceps_effort,triceps_effort\n" + bytes(
        random.Random(1).choices(b"0123456789,.\n", k=(1 << 20) * 2 + 12345)
    )
    with database.session() as s:
        p = PatientRow(code="P1")
        s.add(p)
        s.flush()
        rec = SessionRow(
            patient_id=p.id, file_size=len(data), sha256="0" * 64, format="canonical", warnings=[]
        )
        s.add(rec)
        s.flush()
        insert_session_file(s, rec.id, data)
        sid = rec.id
    with database.session() as s:
        assert s.get(SessionFileRow, sid).data == data


def test_upload_keeps_the_bytes_the_series_and_the_outcomes(database, canonical):
    sid = _import(database, canonical)
    with database.session() as s:
        assert s.get(SessionFileRow, sid).data == canonical
        rec = sessions.get_session(sid, db=s)
        eps = sessions.load_episodes(rec.patient, db=s, session_ids=[sid])
        stored = {
            r.episode_id: r.metrics
            for r in s.execute(select(OutcomeRow.episode_id, OutcomeRow.metrics))
        }
    fresh = ingest(canonical, UploadMeta(task="vertical")).episodes
    assert [e.samples for e in eps] == [e.samples for e in fresh]
    for a, b in zip(eps, fresh, strict=True):
        for f in ("time_s", "angle_deg", "biceps_effort", "triceps_effort"):
            assert np.array_equal(getattr(a, f), getattr(b, f))  # bit for bit
    # the outcomes stored at upload are those of one batch over every episode
    for e, o in zip(eps, om.outcomes_many(*_concat(fresh)), strict=True):
        assert stored[e.id] == o.metrics


def _answer_equals_the_orm_answer(db: Database, sid: int) -> SessionOut:
    """``session_answer`` (one Core query) is what validating the ORM session gives."""
    with db.session() as s:
        rec = sessions.get_session(sid, db=s)
        fast = sessions.session_answer(rec, db=s)
        assert fast == SessionOut.model_validate(rec)
        assert fast.episodes
        return fast


def test_session_answer_is_the_orm_answer(database, canonical):
    sid = _import(database, canonical)
    answer = _answer_equals_the_orm_answer(database, sid)
    assert all(e.outcomes is not None and e.outcomes.metrics for e in answer.episodes)
    # an episode whose outcomes are not computed (yet) answers null, as before
    with database.session() as s:
        first = s.scalars(select(EpisodeRow.id).where(EpisodeRow.session_id == sid)).first()
        s.execute(delete(OutcomeRow).where(OutcomeRow.episode_id == first))
    assert _answer_equals_the_orm_answer(database, sid).episodes[0].outcomes is None


def _concat(eps: list[Episode]) -> tuple[np.ndarray, ...]:
    starts = np.cumsum([0] + [e.samples for e in eps[:-1]])
    series = ("time_s", "angle_deg", "biceps_effort", "triceps_effort")
    return (*(np.concatenate([getattr(e, f) for e in eps]) for f in series), starts)


def test_outcomes_in_batches_equal_one_batch(monkeypatch):
    eps = _episodes(n_pairs=4, per_pair=5)
    whole = outcome_store.compute(eps)
    monkeypatch.setattr(episode_outcomes, "BATCH_SAMPLES", 1500)  # a few episodes a batch
    parts = outcome_store.compute(eps)
    assert len(parts) == len(whole)
    for a, b in zip(parts, whole, strict=True):
        assert (a.metrics, a.flexion, a.extension) == (b.metrics, b.flexion, b.extension)
        for c in om.MOVEMENT_COLUMNS:
            x, y = a.movements[c], b.movements[c]
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f")


def test_movement_arrays_serialise_as_the_tables_do():
    res = outcome_store.compute(_episodes())
    assert any(np.isnan(o.movements["sparc"]).any() for o in res)  # nulls are covered
    got = [orjson.dumps(a, option=orjson.OPT_SERIALIZE_NUMPY) for a in om.movement_arrays(res)]
    assert got == [orjson.dumps(t) for t in om.movement_tables(res)]


def test_sample_rate_is_the_median_step():
    rng = np.random.default_rng(0)
    for n in [*range(2, 30), 999, 1000]:
        t = np.cumsum(rng.choice([0.05, 0.0500001, 0.049, 0.1, 1 / 3], n))
        e = Episode("vertical", 20, 25, t, t, t, t)
        step = float(np.median(np.diff(t)))
        assert e.sample_rate_hz == 1.0 / step


def test_episode_checked_skips_only_the_checks():
    t = np.arange(5, dtype=float)
    with pytest.raises(ValueError, match="NaN or infinite"):
        Episode("v", 20, 25, t, t * np.nan, t, t)
    e = Episode("v", np.float64(20), 25, t, t, t, t, checked=True)
    assert type(e.biceps_threshold) is float and e.samples == 5


def _bounds(chunks: list[bytes], limit: int) -> tuple:
    lb = LineBounds(limit=limit)
    try:
        for c in chunks:
            lb.feed(c)
    except IngestError as e:
        return ("refused", e.problems[0].row)
    return ("ok", lb.lines, lb.current)


def test_line_bound_on_network_reads_matches_the_array_scan():
    rng = random.Random(0)
    for _ in range(2000):
        lines = [
            b"x" * rng.choice([0, 1, 5, 30, 49, 50, 51, 60]) for _ in range(rng.randint(1, 12))
        ]
        data = b"\n".join(lines) + (b"\n" if rng.random() < 0.5 else b"")
        cuts, pos = [], 0
        while pos < len(data):
            n = rng.choice([1, 3, 7, 20, 50, 80])
            cuts.append(data[pos : pos + n])
            pos += n
        # bytes no longer than the bound take the short path; bytearray always the scan
        assert _bounds(cuts, 50) == _bounds([bytearray(c) for c in cuts], 50)


def test_line_bound_names_carriage_return_line_ends():
    """A first line over the bound that holds carriage returns (a CR-only file) is refused
    as such, by either path; a long first line without one stays ``line_too_long``."""
    cr = b"0.05,30,20,10,20,25\r" * 10
    for chunks in ([cr[i : i + 7] for i in range(0, len(cr), 7)], [bytearray(cr)]):
        lb = LineBounds(limit=50)
        with pytest.raises(IngestError) as e:
            for c in chunks:
                lb.feed(c)
        assert e.value.problems[0].code == "cr_line_endings"
    assert _bounds([b"x" * 80], 50) == ("refused", 1)
    lb = LineBounds(limit=50)
    with pytest.raises(IngestError) as e:
        lb.feed(b"x" * 80)
    assert e.value.problems[0].code == "line_too_long"
    # a CR inside a later line does not make a long line a CR-only file
    assert _bounds([b"ab\n", b"\r" + b"x" * 80], 50) == ("refused", 2)


def test_line_bound_tells_a_bare_cr_from_a_crlf_split_between_pieces():
    cr_only = b"time_s,angle_deg\r" + b"0.05,30\r" * 20_000 + b"\n"  # an LF at the very end
    crlf_long_header = b"h" * 70_000 + b"\r\n0,1\r\n"
    for data, code in ((cr_only, "cr_line_endings"), (crlf_long_header, "line_too_long")):
        cut = data.index(b"\r") + 1  # the first piece ends right after the first CR
        for pieces in (
            [data],
            [data[:cut], data[cut:]],
            [data[i : i + 4096] for i in range(0, len(data), 4096)],
        ):
            lb = LineBounds()
            with pytest.raises(IngestError) as e:
                for p in pieces:
                    lb.feed(p)
            assert e.value.problems[0].code == code, (code, len(pieces))
    # an ordinary CRLF file split after a CR passes
    lb = LineBounds()
    for p in (b"a,b\r", b"\n1,2\r\n", b"3,4\r\n"):
        lb.feed(p)
    assert lb.lines == 3 and not lb.cr_in_first


def test_stream_bound_reads_utf16_as_the_text_it_is():
    """A UTF-16 upload is bounded on its decoded lines, pieces split at odd bytes."""

    def feed(text: str, encoding: str = "utf-16-le", piece: int = 4097) -> StreamBounds:
        mark = b"\xff\xfe" if encoding == "utf-16-le" else b"\xfe\xff"
        data = mark + text.encode(encoding)
        sb = StreamBounds()
        for i in range(0, len(data), piece):
            sb.feed(data[i : i + piece])
        return sb

    # 30,000 of U+4E0A: a 0x0A byte in every character, 90 KB as UTF-8: one line, refused
    with pytest.raises(IngestError) as e:
        feed("a,b\n" + "\u4e0a" * 30_000 + "\n")
    assert (e.value.problems[0].code, e.value.problems[0].row) == ("line_too_long", 2)
    # 40,000 ASCII characters: 80 KB of UTF-16, 40 KB of text: within the bound
    for enc in ("utf-16-le", "utf-16-be"):
        assert feed("a,b\n" + "x" * 40_000 + "\n", enc).bounds.lines == 2
    sb = StreamBounds()
    sb.feed(b"a")  # one byte: the mark cannot be told yet
    sb.feed(b",b\n")
    assert sb.bounds.lines == 1


def test_checkpoints_run_after_commits_not_in_them(tmp_path):
    url = f"sqlite:///{tmp_path / 'c.db'}"
    migrate.upgrade(url)
    db = Database(url, background_checkpoints=True)
    try:
        assert db.checkpointer is not None
        with db.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar() == 0
        done = db.checkpointer.done
        data = to_canonical_csv(_episodes(n_pairs=1, per_pair=2))
        _import(db, data)
        assert db.checkpointer.wait(done + 1, timeout=60)
        with db.engine.connect() as conn:
            _busy, log, copied = conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)").one()
        assert log == copied  # every frame of the upload is in the database file
    finally:
        db.dispose()
    plain = Database(url)  # other processes keep SQLite's own checkpoints
    try:
        assert plain.checkpointer is None
        with plain.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar() == 1000
    finally:
        plain.dispose()


def test_upload_on_postgresql_keeps_the_bytes_and_series(pg_url, canonical):
    migrate.upgrade(pg_url)
    db = Database(pg_url)
    try:
        sid = _import(db, canonical)
        _answer_equals_the_orm_answer(db, sid)
        with db.session() as s:
            assert s.get(SessionFileRow, sid).data == canonical
            blobs = s.scalars(select(EpisodeSeriesRow.angle_deg)).all()
        fresh = ingest(canonical, UploadMeta(task="vertical")).episodes
        assert [decode_array(b).tolist() for b in blobs] == [e.angle_deg.tolist() for e in fresh]
    finally:
        db.dispose()


def test_streamed_digest_is_the_files(client, patient, canonical):
    r = client.post(
        f"/api/v1/patients/{patient['id']}/sessions",
        files={"file": ("c.csv", canonical, "text/csv")},
        data={"task": "vertical"},
    )
    assert r.status_code == 201, r.text
    assert r.json()["sha256"] == hashlib.sha256(canonical).hexdigest()


def test_the_database_keeps_each_recording_once_per_patient(database, canonical):
    """The unique index behind the duplicate check (a concurrent upload of the same
    recording that loses the race is refused by it): another file's bytes, same episodes."""
    import dataclasses

    from sqlalchemy.exc import IntegrityError

    result = ingest(canonical, UploadMeta(task="vertical"))
    again = dataclasses.replace(result, sha256="0" * 64)  # another file of that recording
    with database.session() as s:
        p, q = PatientRow(code="P1"), PatientRow(code="P2")
        s.add_all([p, q])
        s.flush()
        sessions.store_session(p, result, canonical, db=s)
        with pytest.raises(IntegrityError), s.begin_nested():
            sessions.store_session(p, again, canonical, db=s)
        sessions.store_session(q, again, canonical, db=s)  # another patient's: stored
        stored = s.scalars(select(SessionRow.content_sha256)).all()
    assert stored == [result.content_sha256] * 2


def test_a_stored_recording_digest_is_the_one_its_series_give_back(database, canonical):
    """What migration 0009 computes from stored series is what the upload stored."""
    from backend.ingest.recording import recording_sha256

    sid = _import(database, canonical)
    with database.session() as s:
        rec = s.get(SessionRow, sid)
        loaded = sessions.load_episodes(rec.patient, db=s, session_ids=[sid])
        assert rec.content_sha256 == recording_sha256(loaded)


@pytest.mark.postgres
def test_two_files_of_one_recording_uploaded_at_once_store_it_once(pg_url, canonical):
    """The second upload checks before the first commits, waits on the unique index, and,
    refused by it, answers the first one's session: one session, nothing else left behind."""
    import threading
    import time

    from sqlalchemy import text

    from tests.conftest import table_counts

    migrate.upgrade(pg_url)
    db = Database(pg_url)
    try:
        with db.session() as s:
            pid = patients.create_patient("P-RACE", db=s).id
        before = table_counts(db)
        crlf = canonical.replace(b"\n", b"\r\n")  # another file of the same recording
        meta = UploadMeta(task="vertical")
        second: dict = {}

        def upload_second() -> None:
            with db.session() as s:
                got, dup = sessions.import_session(
                    s.get(PatientRow, pid), "b.csv", crlf, meta, db=s
                )
                second.update(id=got.id, duplicate=dup)

        with db.session() as s:
            first, dup = sessions.import_session(
                s.get(PatientRow, pid), "a.csv", canonical, meta, db=s
            )
            assert not dup
            thread = threading.Thread(target=upload_second)
            thread.start()
            with db.engine.connect() as watch:  # until the second waits on the first's row
                waiting = text(
                    "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() "
                    "AND wait_event_type = 'Lock'"
                )
                while not watch.execute(waiting).scalar() and thread.is_alive():
                    time.sleep(0.05)
                    watch.rollback()
            assert thread.is_alive()  # it waits: it did not see the first, uncommitted
            first_id = first.id
        thread.join(60)
        assert second == {"id": first_id, "duplicate": True}
        after = table_counts(db)
        assert after["session"] == before["session"] + 1
        assert after["episode"] == before["episode"] + len(ingest(canonical, meta).episodes)
    finally:
        db.dispose()
