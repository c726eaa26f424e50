"""Migrations: empty and populated SQLite, fresh PostgreSQL, up and down again."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import inspect, text

from backend import migrate
from backend.db import Base, Database, PatientRow
from tests.conftest import table_counts

FIRST = "0001"  # the revision that created patients, sessions and episodes


def _tables(url: str) -> set[str]:
    db = Database(url)
    try:
        return set(inspect(db.engine).get_table_names()) - {"alembic_version"}
    finally:
        db.dispose()


def _episodes():
    from models.episode import Episode

    t = np.arange(120) * 0.05
    return [
        Episode(
            index=i,
            task="vertical",
            biceps_threshold=20.0 + 5 * i,
            triceps_threshold=25.0,
            time_s=t,
            angle_deg=45 + (30 + 5 * i) * np.sin(2 * np.pi * t / 3),
            biceps_effort=np.full(120, 30.0),
            triceps_effort=np.full(120, 5.0),
        )
        for i in range(3)
    ]


def _populate(db: Database) -> None:
    """Three episodes written with the columns of revision 0001 (Core, not today's services:
    the rows must be what a database of that revision could hold)."""
    import datetime as dt

    import sqlalchemy as sa

    from backend.db import encode_array

    now = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    t = sa.table
    c = sa.column
    patient = t("patient", c("id"), c("code"), c("created_at"), c("updated_at"))
    session = t(
        "session", c("id"), c("patient_id"), c("file_size"), c("sha256"), c("format"),
        c("warnings", sa.JSON), c("created_at"),
    )  # fmt: skip
    raw = t("session_file", c("session_id"), c("data"))
    episode = t(
        "episode", c("id"), c("session_id"), c("patient_id"), c("index"), c("task"),
        c("biceps_threshold"), c("triceps_threshold"), c("samples"), c("duration_s"),
        c("flags", sa.JSON),
    )  # fmt: skip
    series = t(
        "episode_series", c("episode_id"), c("time_s"), c("angle_deg"), c("biceps_effort"),
        c("triceps_effort"),
    )  # fmt: skip
    eps = _episodes()
    with db.engine.begin() as conn:
        conn.execute(
            patient.insert(), [{"id": 1, "code": "MIG-1", "created_at": now, "updated_at": now}]
        )
        conn.execute(
            session.insert(),
            [{"id": 1, "patient_id": 1, "file_size": 3, "sha256": "ab" * 32, "format": "canonical",
              "warnings": [], "created_at": now}],
        )  # fmt: skip
        conn.execute(raw.insert(), [{"session_id": 1, "data": b"raw"}])
        conn.execute(
            episode.insert(),
            [
                {"id": i + 1, "session_id": 1, "patient_id": 1, "index": i, "task": e.task,
                 "biceps_threshold": e.biceps_threshold, "triceps_threshold": e.triceps_threshold,
                 "samples": e.samples, "duration_s": float(e.time_s[-1]), "flags": []}
                for i, e in enumerate(eps)
            ],
        )  # fmt: skip
        conn.execute(
            series.insert(),
            [
                {"episode_id": i + 1, **{f: encode_array(getattr(e, f)) for f in
                 ("time_s", "angle_deg", "biceps_effort", "triceps_effort")}}
                for i, e in enumerate(eps)
            ],
        )  # fmt: skip


def _check_outcomes_filled(db: Database) -> None:
    """The outcomes migration computed every stored episode, as an upload would have."""
    from sqlalchemy import select

    from backend.db import OutcomeRow
    from models.outcomes import OUTCOMES_VERSION, episode_outcomes

    with db.session() as s:
        rows = {r.episode_id: r for r in s.scalars(select(OutcomeRow))}
        assert sorted(rows) == [1, 2, 3]
        for i, e in enumerate(_episodes()):
            want = episode_outcomes(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort)
            got = rows[i + 1]
            assert got.outcomes_version == OUTCOMES_VERSION
            assert got.metrics == pytest.approx(want.metrics, nan_ok=True)
            assert got.flexion == pytest.approx(want.flexion, nan_ok=True)
            assert got.movements["start_s"] == pytest.approx(list(want.movements["start_s"]))
            assert got.metrics["range_deg"] == pytest.approx(np.ptp(e.angle_deg))


def test_empty_sqlite_up_down_up(tmp_path):
    url = f"sqlite:///{tmp_path / 'x.db'}"
    migrate.upgrade(url)
    assert _tables(url) == {t.name for t in Base.metadata.sorted_tables}
    migrate.downgrade(url, "base")
    assert _tables(url) == set()
    migrate.upgrade(url)
    assert migrate.current(url) is not None


def test_a_new_sqlite_file_gets_the_product_page_size_and_an_old_one_keeps_its_own(tmp_path):
    """Migrations create the file with ``SQLITE_PAGE_SIZE`` pages (ADR 0001); a database
    created before (SQLite's 4096) is opened, migrated and written as it is."""
    import sqlite3

    from backend.db import SQLITE_PAGE_SIZE

    assert SQLITE_PAGE_SIZE != 4096
    new = tmp_path / "new.db"
    migrate.upgrade(f"sqlite:///{new}")
    old = tmp_path / "old.db"
    with sqlite3.connect(old) as conn:
        conn.execute("PRAGMA page_size=4096")
        conn.execute("CREATE TABLE made_before (x)")
    migrate.upgrade(f"sqlite:///{old}")
    for path, size in ((new, SQLITE_PAGE_SIZE), (old, 4096)):
        db = Database(f"sqlite:///{path}")
        with db.session() as s:
            s.add(PatientRow(code=f"P-{path.stem}"))
        with db.engine.connect() as conn:
            assert conn.execute(text("PRAGMA page_size")).scalar() == size, path.name
            assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        db.dispose()


def test_populated_sqlite_upgrades_and_downgrades_keeping_rows(tmp_path):
    """Rows written at the first revision survive every later upgrade and the way back to it.

    SQLite batch mode recreates tables: with foreign keys on, that would cascade
    and wipe child rows, so this runs on a database with children in every table.
    """
    url = f"sqlite:///{tmp_path / 'x.db'}"
    migrate.upgrade(url, FIRST)
    db = Database(url)
    _populate(db)
    before = table_counts(db)
    assert before["episode"] == 3 and before["episode_series"] == 3 and before["session_file"] == 1
    migrate.upgrade(url)
    after = table_counts(db)
    assert {k: after[k] for k in before} == before
    assert after["episode_outcome"] == 3
    _check_outcomes_filled(db)
    migrate.downgrade(url, FIRST)
    assert table_counts(db) == before
    assert set(table_counts(db)) == set(before)
    db.dispose()


def test_runtime_connections_enforce_foreign_keys(database):
    with database.engine.connect() as conn:
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"


@pytest.mark.postgres
def test_postgres_up_down(pg_url):
    migrate.upgrade(pg_url, FIRST)
    db = Database(pg_url)
    _populate(db)
    migrate.upgrade(pg_url)
    assert _tables(pg_url) == {t.name for t in Base.metadata.sorted_tables}
    assert table_counts(db)["episode"] == 3
    _check_outcomes_filled(db)
    db.dispose()
    migrate.downgrade(pg_url, "base")
    assert _tables(pg_url) == set()


def test_models_and_migrations_agree(tmp_path):
    """Autogenerate against the migrated schema finds nothing to do."""
    from alembic.autogenerate import compare_metadata
    from alembic.runtime.migration import MigrationContext

    url = f"sqlite:///{tmp_path / 'x.db'}"
    migrate.upgrade(url)
    db = Database(url)
    with db.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    db.dispose()
    assert diff == []


def test_0009_gives_stored_sessions_the_digest_an_upload_of_their_recording_has(tmp_path, caplog):
    """Migration 0009 fills the recording digest of every stored session from its series:
    the same file uploaded after the upgrade is that session's recording; a recording
    stored twice before it keeps the digest on the first session only (both stay)."""
    import sqlalchemy as sa

    from backend import sessions
    from backend.db import SessionRow
    from backend.ingest import UploadMeta
    from backend.ingest.recording import recording_sha256
    from backend.ingest.writers import to_canonical_csv

    url = f"sqlite:///{tmp_path / 'x.db'}"
    migrate.upgrade(url, FIRST)
    db = Database(url)
    _populate(db)
    with db.engine.begin() as conn:  # session 2: session 1's recording again, as 0001 allowed
        conn.execute(
            text(
                "INSERT INTO session (id, patient_id, file_size, sha256, format, warnings, "
                "created_at) SELECT 2, patient_id, file_size, :sha, format, warnings, created_at "
                "FROM session WHERE id = 1"
            ),
            {"sha": "cd" * 32},
        )
        conn.execute(
            text(
                'INSERT INTO episode (id, session_id, patient_id, "index", task, '
                "biceps_threshold, triceps_threshold, samples, duration_s, flags) SELECT id + 3, "
                '2, patient_id, "index", task, biceps_threshold, triceps_threshold, samples, '
                "duration_s, flags FROM episode"
            )
        )
        conn.execute(
            text(
                "INSERT INTO episode_series (episode_id, time_s, angle_deg, biceps_effort, "
                "triceps_effort) SELECT episode_id + 3, time_s, angle_deg, biceps_effort, "
                "triceps_effort FROM episode_series"
            )
        )
    with caplog.at_level("WARNING", logger="alembic.runtime.migration"):
        migrate.upgrade(url)
    assert "session 2 repeats the recording of session 1 (patient 1)" in caplog.text
    before = table_counts(db)
    with db.session() as s:
        digests = dict(s.execute(sa.select(SessionRow.id, SessionRow.content_sha256)).all())
        assert digests == {1: recording_sha256(_episodes()), 2: None}
        patient = s.get(PatientRow, 1)
        data = to_canonical_csv(_episodes())
        got, duplicate = sessions.import_session(
            patient, "again.csv", data, UploadMeta(task="vertical"), db=s
        )
        assert duplicate and got.id == 1
    assert table_counts(db) == before
    db.dispose()


def _device_up_down(url: str) -> None:
    """Migration 0011 adds the patient's device (side, serial), empty for a stored patient;
    its downgrade drops both and keeps every row, and the upgrade runs again."""
    import sqlalchemy as sa

    migrate.upgrade(url, FIRST)
    db = Database(url)
    _populate(db)
    migrate.upgrade(url, "0010")
    migrate.upgrade(url, "0011")
    patient = sa.table(
        "patient", sa.column("id"), sa.column("device_side"), sa.column("device_serial")
    )
    with db.engine.begin() as conn:
        assert conn.execute(sa.select(patient.c.device_side, patient.c.device_serial)).all() == [
            (None, None)
        ]
        conn.execute(patient.update().values(device_side="left", device_serial="MP2-0042"))
    before = table_counts(db)
    migrate.downgrade(url, "0010")
    cols = {c["name"] for c in inspect(db.engine).get_columns("patient")}
    assert not cols & {"device_side", "device_serial"} and {"code", "code_skeleton"} <= cols
    assert table_counts(db) == before
    migrate.upgrade(url)
    with db.session() as s:
        p = s.get(PatientRow, 1)
        assert (p.code, p.device_side, p.device_serial) == ("MIG-1", None, None)
    db.dispose()


def test_0011_patient_device_up_down_sqlite(tmp_path):
    _device_up_down(f"sqlite:///{tmp_path / 'x.db'}")


@pytest.mark.postgres
def test_0011_patient_device_up_down_postgres(pg_url):
    _device_up_down(pg_url)


def _check_preferences_up_and_down(url: str) -> None:
    """Migration 0012 adds the preference table (rows deleted with their patient) and its
    downgrade drops it, keeping every other row."""
    import datetime as dt

    import sqlalchemy as sa

    from backend.db import PreferenceRow

    migrate.upgrade(url, FIRST)
    db = Database(url)
    _populate(db)
    migrate.upgrade(url, "0011")
    assert "preference" not in _tables(url)
    migrate.upgrade(url, "0012")
    assert "preference" in _tables(url)
    with db.session() as s:
        s.add(
            PreferenceRow(
                patient_id=1, task="vertical", better_biceps=20.0, better_triceps=25.0,
                worse_biceps=25.0, worse_triceps=25.0, same=False, note="lighter",
                created_at=dt.datetime(2026, 1, 2, tzinfo=dt.UTC),
            )
        )  # fmt: skip
    before = table_counts(db)
    assert before["preference"] == 1
    migrate.downgrade(url, "0011")
    after = table_counts(db)
    assert "preference" not in after
    assert after == {k: v for k, v in before.items() if k != "preference"}
    migrate.upgrade(url)
    with db.engine.begin() as conn:  # the foreign key deletes a patient's preferences with it
        conn.execute(
            sa.text(
                "INSERT INTO preference (patient_id, task, better_biceps, better_triceps, "
                "worse_biceps, worse_triceps, same, created_at) VALUES (1, 'vertical', 20, 25, "
                "25, 25, :same, :at)"
            ),
            {"same": True, "at": dt.datetime(2026, 1, 3, tzinfo=dt.UTC)},
        )
    with db.session() as s:
        s.delete(s.get(PatientRow, 1))
    assert table_counts(db)["preference"] == 0
    db.dispose()


def test_0012_preferences_sqlite(tmp_path):
    _check_preferences_up_and_down(f"sqlite:///{tmp_path / 'x.db'}")


@pytest.mark.postgres
def test_0012_preferences_postgres(pg_url):
    _check_preferences_up_and_down(pg_url)
