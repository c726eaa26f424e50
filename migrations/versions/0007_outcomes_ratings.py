"""episode outcomes and ratings; outcomes of the sessions already stored

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import numpy as np
import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: Episodes computed per statement while filling the table for stored sessions.
BATCH = 200


def upgrade() -> None:
    op.create_table(
        "episode_outcome",
        sa.Column("episode_id", sa.Integer(), nullable=False),
        sa.Column("outcomes_version", sa.Integer(), nullable=False),
        sa.Column("metrics", sa.JSON(), nullable=False),
        sa.Column("flexion", sa.JSON(), nullable=False),
        sa.Column("extension", sa.JSON(), nullable=False),
        sa.Column("movements", sa.JSON(), nullable=False),
        sa.Column("computed_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["episode_id"],
            ["episode.id"],
            name=op.f("fk_episode_outcome_episode_id_episode"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("episode_id", name=op.f("pk_episode_outcome")),
    )
    with op.batch_alter_table("episode_outcome", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_episode_outcome_outcomes_version"), ["outcomes_version"], unique=False
        )
    op.create_table(
        "rating",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("patient_id", sa.Integer(), nullable=False),
        sa.Column("episode_id", sa.Integer(), nullable=True),
        sa.Column("task", sa.String(length=64), nullable=False),
        sa.Column("biceps_threshold", sa.Float(), nullable=False),
        sa.Column("triceps_threshold", sa.Float(), nullable=False),
        sa.Column("rating", sa.Integer(), nullable=False),
        sa.Column("note", sa.Text(), nullable=True),
        sa.Column("rated_by", sa.String(length=64), nullable=True),
        sa.Column("rated_by_name", sa.String(length=100), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["episode_id"],
            ["episode.id"],
            name=op.f("fk_rating_episode_id_episode"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["patient_id"],
            ["patient.id"],
            name=op.f("fk_rating_patient_id_patient"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rating")),
    )
    with op.batch_alter_table("rating", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_rating_episode_id"), ["episode_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_rating_patient_id"), ["patient_id"], unique=False)
    _fill()


def _fill() -> None:
    """Outcomes of every episode already stored, ``BATCH`` episodes per computation.

    The tables are named here (not imported from backend.db, which moves on); the
    metrics come from ``backend.outcomes.store.outcome_rows``, the upload's own code, so a
    migrated episode and an uploaded one hold the same numbers.
    """
    from backend.outcomes.store import outcome_rows
    from models.episode import Episode

    conn = op.get_bind()
    episode = sa.table(
        "episode",
        sa.column("id", sa.Integer),
        sa.column("task", sa.String),
        sa.column("biceps_threshold", sa.Float),
        sa.column("triceps_threshold", sa.Float),
    )
    series = sa.table(
        "episode_series",
        sa.column("episode_id", sa.Integer),
        sa.column("time_s", sa.LargeBinary),
        sa.column("angle_deg", sa.LargeBinary),
        sa.column("biceps_effort", sa.LargeBinary),
        sa.column("triceps_effort", sa.LargeBinary),
    )
    target = sa.table(
        "episode_outcome",
        sa.column("episode_id", sa.Integer),
        sa.column("outcomes_version", sa.Integer),
        sa.column("metrics", sa.JSON),
        sa.column("flexion", sa.JSON),
        sa.column("extension", sa.JSON),
        sa.column("movements", sa.JSON),
        sa.column("computed_at", sa.DateTime(timezone=True)),
    )
    ids = [i for (i,) in conn.execute(sa.select(episode.c.id).order_by(episode.c.id))]
    for lo in range(0, len(ids), BATCH):
        chunk = ids[lo : lo + BATCH]
        rows = conn.execute(
            sa.select(
                episode.c.id,
                episode.c.task,
                episode.c.biceps_threshold,
                episode.c.triceps_threshold,
                series.c.time_s,
                series.c.angle_deg,
                series.c.biceps_effort,
                series.c.triceps_effort,
            )
            .join(series, series.c.episode_id == episode.c.id)
            .where(episode.c.id.in_(chunk))
            .order_by(episode.c.id)
        ).all()
        episodes = [
            Episode(task, th_b, th_t, *(np.frombuffer(b, dtype="<f8") for b in blobs), id=ep_id)
            for ep_id, task, th_b, th_t, *blobs in rows
        ]
        values = outcome_rows([e.id for e in episodes], episodes)
        if values:
            conn.execute(target.insert(), values)


def downgrade() -> None:
    with op.batch_alter_table("rating", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_rating_patient_id"))
        batch_op.drop_index(batch_op.f("ix_rating_episode_id"))
    op.drop_table("rating")
    with op.batch_alter_table("episode_outcome", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_episode_outcome_outcomes_version"))
    op.drop_table("episode_outcome")
