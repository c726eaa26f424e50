"""Reading rows: one page of a query (``patient_page``: of a patient's rows, newest first), a
row by id or a 404 (``NotFound``), and what a foreign-key violation looks like. Every function takes the database session as the keyword-only ``db``.
"""

from __future__ import annotations

from typing import Any, TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.errors import not_found


def page(
    stmt: Select, *order_by: Any, db: Session, limit: int, offset: int
) -> tuple[list[Any], int]:
    """One page of ``stmt``'s rows in ``order_by`` order, and how many rows there are in all."""
    total = db.scalar(select(func.count()).select_from(stmt.order_by(None).subquery())) or 0
    rows = db.scalars(stmt.order_by(*order_by).limit(limit).offset(offset)).all()
    return list(rows), total


def patient_page(
    table: Any, patient_id: int, *, db: Session, task: str | None, limit: int, offset: int
) -> tuple[list[Any], int]:
    """One page of ``table``'s rows of a patient (of one ``task`` when given), newest first
    (``created_at``, then ``id``): the ratings, the applied settings and the preferences."""
    stmt = select(table).where(table.patient_id == patient_id)
    if task is not None:
        stmt = stmt.where(table.task == task)
    return page(stmt, table.created_at.desc(), table.id.desc(), db=db, limit=limit, offset=offset)


T = TypeVar("T")


def get_or_404(table: type[T], ident: int, what: str, *, db: Session) -> T:
    """The row of ``table`` with primary key ``ident``, or a 404 naming ``what``."""
    row = db.get(table, ident)
    if row is None:
        raise not_found(what, ident)
    return row


def is_foreign_key_violation(exc: IntegrityError) -> bool:
    """Whether the database refused a row because the row it refers to is gone."""
    orig = exc.orig
    return (
        getattr(orig, "sqlstate", None) == "23503"  # PostgreSQL foreign_key_violation
        or getattr(orig, "sqlite_errorname", None) == "SQLITE_CONSTRAINT_FOREIGNKEY"
    )
