"""the patient's device: which arm it is fitted to and its serial number (ADR 0024)

Two optional columns on ``patient``: ``device_side`` ("left" or "right", the arm the
MyoPro is fitted to) and ``device_serial`` (the serial number printed on it), shown in
the fitting report and exported in FHIR (``Device.serialNumber``). Nothing is filled
in: a stored patient has no device recorded until the clinician enters it.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-24
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
# Self-contained: it only adds two nullable columns to the patient table.
down_revision: str | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # ADD COLUMN needs no table rebuild on SQLite (the sqlite_sequence row stays).
    op.add_column("patient", sa.Column("device_side", sa.String(length=8), nullable=True))
    op.add_column("patient", sa.Column("device_serial", sa.String(length=40), nullable=True))


def downgrade() -> None:
    # Plain DROP COLUMN, in place on PostgreSQL and on SQLite (3.35 and later): the table is
    # not rebuilt, so its rows, children and high-water mark (migration 0004) stay as they are.
    op.drop_column("patient", "device_serial")
    op.drop_column("patient", "device_side")
