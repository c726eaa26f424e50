"""patient codes in NFC with their confusable skeleton (ADR 0016)

Every stored code is rewritten in Unicode NFC (canonically equivalent, so the same
text) and gets its UTS #39 skeleton in ``patient.code_skeleton``, indexed:
``backend.patients`` refuses a new code whose skeleton a patient the caller sees
already has, in one indexed query. The index is not unique: codes are unique per
user, not in the database (ADR 0004), and an old database may hold look-alike
codes; they are kept as they are (the admin renames one).

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-24
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
# Self-contained: it only adds a column (and its index) to the patient table.
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _keep_high_water(change) -> None:  # noqa: ANN001
    """Run ``change``; on SQLite, recreating the table drops its ``sqlite_sequence`` row
    (the high-water mark of migration 0004), so carry it over (as migration 0005 does)."""
    conn = op.get_bind()
    sqlite = conn.dialect.name == "sqlite"
    q = sa.text("SELECT seq FROM sqlite_sequence WHERE name = 'patient'")
    seq = conn.scalar(q) if sqlite else None
    change()
    if seq is not None:
        conn.execute(sa.text("DELETE FROM sqlite_sequence WHERE name = 'patient'"))
        conn.execute(
            sa.text("INSERT INTO sqlite_sequence (name, seq) VALUES ('patient', :n)"), {"n": seq}
        )


def upgrade() -> None:
    from backend.labels import code_skeleton, normal_code

    op.add_column("patient", sa.Column("code_skeleton", sa.Text(), nullable=True))
    conn = op.get_bind()
    patient = sa.table("patient", sa.column("id"), sa.column("code"), sa.column("code_skeleton"))
    rows = conn.execute(sa.select(patient.c.id, patient.c.code)).all()
    for ident, code in rows:
        nfc = normal_code(code)
        conn.execute(
            patient.update()
            .where(patient.c.id == ident)
            .values(code=nfc, code_skeleton=code_skeleton(nfc))
        )

    def change() -> None:
        with op.batch_alter_table("patient", table_kwargs={"sqlite_autoincrement": True}) as b:
            b.alter_column("code_skeleton", existing_type=sa.Text(), nullable=False)
            b.create_index("ix_patient_code_skeleton", ["code_skeleton"], unique=False)

    _keep_high_water(change)


def downgrade() -> None:
    # The codes stay in NFC: the same text as before.
    def change() -> None:
        with op.batch_alter_table("patient", table_kwargs={"sqlite_autoincrement": True}) as b:
            b.drop_index("ix_patient_code_skeleton")
            b.drop_column("code_skeleton")

    _keep_high_water(change)
