"""session content digest: one recording per patient, whatever its file; digests of the
sessions already stored

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-24
"""

import logging
from collections.abc import Sequence

import numpy as np
import sqlalchemy as sa
from alembic import op

revision: str = "0009"
# Self-contained: it adds a column and its constraint to session and fills it.
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: episodes fetched from the database at a time while the digests are computed
BATCH = 64

log = logging.getLogger("alembic.runtime.migration")


def upgrade() -> None:
    # a column and a unique index: SQLite alters the table in place (a unique constraint
    # would recreate it, and with it the AUTOINCREMENT high-water mark of migration 0004)
    with op.batch_alter_table("session") as batch:
        batch.add_column(sa.Column("content_sha256", sa.String(length=64), nullable=True))
        batch.create_index(
            "uq_session_patient_content_sha256", ["patient_id", "content_sha256"], unique=True
        )
    _fill()


def _fill() -> None:
    """The digest of every stored session, from its stored series, here rather than later
    (ADR 0018): an upload right after the upgrade finds the recordings already stored.

    The tables are named here (not imported from backend.db, which moves on); the digest
    comes from ``backend.ingest.recording``, the upload's own code, so a migrated session
    and an uploaded one hold the same digest. A session that repeats the recording of an
    earlier session of its patient (stored twice before this revision) keeps no digest:
    both stay, and the upgrade names them.
    """
    from backend.ingest.recording import RecordingDigest
    from models.episode import Episode

    conn = op.get_bind()
    session = sa.table(
        "session",
        sa.column("id", sa.Integer),
        sa.column("patient_id", sa.Integer),
        sa.column("content_sha256", sa.String),
    )
    episode = sa.table(
        "episode",
        sa.column("id", sa.Integer),
        sa.column("session_id", sa.Integer),
        sa.column("index", sa.Integer),
        sa.column("task", sa.String),
        sa.column("biceps_threshold", sa.Float),
        sa.column("triceps_threshold", sa.Float),
        sa.column("biceps_gain", sa.Float),
        sa.column("triceps_gain", sa.Float),
    )
    series = sa.table(
        "episode_series",
        sa.column("episode_id", sa.Integer),
        sa.column("time_s", sa.LargeBinary),
        sa.column("angle_deg", sa.LargeBinary),
        sa.column("biceps_effort", sa.LargeBinary),
        sa.column("triceps_effort", sa.LargeBinary),
    )
    owner = dict(conn.execute(sa.select(session.c.id, session.c.patient_id)).all())
    digests: dict[int, RecordingDigest] = {}
    # streamed: one batch of episodes' arrays in memory at a time
    rows = conn.execute(
        sa.select(
            episode.c.session_id,
            episode.c.task,
            episode.c.biceps_threshold,
            episode.c.triceps_threshold,
            episode.c.biceps_gain,
            episode.c.triceps_gain,
            series.c.time_s,
            series.c.angle_deg,
            series.c.biceps_effort,
            series.c.triceps_effort,
        )
        .join(series, series.c.episode_id == episode.c.id)
        .order_by(episode.c.session_id, episode.c.index)
        .execution_options(yield_per=BATCH)  # this statement's, not the connection's
    )
    for sid, task, th_b, th_t, g_b, g_t, *blobs in rows:
        t, angle, e_b, e_t = (np.frombuffer(b, dtype="<f8") for b in blobs)
        e = Episode(task, th_b, th_t, t, angle, e_b, e_t, g_b, g_t, checked=True)
        digests.setdefault(sid, RecordingDigest()).add(e)
    seen: dict[tuple[int, str], int] = {}
    for sid in sorted(digests):
        key = (owner[sid], digests[sid].hexdigest())
        if key in seen:
            log.warning(
                "session %d repeats the recording of session %d (patient %d): it keeps no "
                "content digest; delete one of the two to count its episodes once",
                sid,
                seen[key],
                owner[sid],
            )
            continue
        seen[key] = sid
        conn.execute(session.update().where(session.c.id == sid).values(content_sha256=key[1]))


def downgrade() -> None:
    with op.batch_alter_table("session") as batch:
        batch.drop_index("uq_session_patient_content_sha256")
    # SQLite drops the column in place (3.35+), the table and its high-water mark kept
    with op.batch_alter_table("session", recreate="never") as batch:
        batch.drop_column("content_sha256")
