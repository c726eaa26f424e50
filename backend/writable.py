"""Whether the database can be written: the cause of a refused write, and the health check's.

A full disk (SQLite ``SQLITE_FULL``, PostgreSQL 53100) or a read-only database
(``SQLITE_READONLY``, ``PRAGMA query_only``, PostgreSQL 25006) is not a bug: the API
answers 503 naming the cause (``backend.errors``), reads go on, the audit entry that
cannot be written is logged instead (``backend.auth.audit``), and ``GET /health``
says ``degraded`` with the reason. :func:`cause` tells such an error from others;
:class:`WriteHealth` remembers the last refused write until a write succeeds, and
probes what can be seen without writing (SQLite: ``query_only``, the page limit).
"""

from __future__ import annotations

import logging
import threading

from sqlalchemy import event, text
from sqlalchemy.orm import Session

from backend.db import Database

log = logging.getLogger("exotune")
FULL = "disk full"
READ_ONLY = "read-only"
_SQLITE = {13: FULL, 8: READ_ONLY}  # SQLITE_FULL, SQLITE_READONLY (primary codes)
_SQLSTATE = {"53100": FULL, "25006": READ_ONLY}  # disk_full, read_only_sql_transaction


def cause(exc: BaseException) -> str | None:
    """``"disk full"`` or ``"read-only"`` when ``exc`` is the database refusing a write so.

    The refusal may be what the error was raised while handling: SQLite rolls a whole
    transaction back on ``SQLITE_FULL``, and the savepoint's rollback then fails.
    """
    seen: list[BaseException] = []
    e: BaseException | None = exc
    while e is not None and len(seen) < 8:
        seen.append(e)
        e = e.__cause__ or e.__context__
    for e in [x for err in seen for x in (err, getattr(err, "orig", None))]:
        code = getattr(e, "sqlite_errorcode", None)
        if isinstance(code, int) and (code & 0xFF) in _SQLITE:
            return _SQLITE[code & 0xFF]
        state = getattr(e, "sqlstate", None)
        if state in _SQLSTATE:
            return _SQLSTATE[state]
    return None


def message(why: str) -> str:
    return f"the database cannot be written: {why}"


class WriteHealth:
    """The web process's view of whether its database can be written."""

    def __init__(self, db: Database):
        self.db = db
        self._lock = threading.Lock()
        self._failure: str | None = None
        event.listen(db.sessionmaker, "after_flush", self._flushed)
        event.listen(db.sessionmaker, "after_commit", self._committed)

    def failed(self, why: str) -> None:
        """A write was refused for ``why``: reported until a write succeeds."""
        with self._lock:
            self._failure = why

    def _flushed(self, session: Session, _ctx: object) -> None:
        session.info["wrote"] = True

    def _committed(self, session: Session) -> None:
        if session.info.pop("wrote", False):
            with self._lock:
                self._failure = None

    def reason(self) -> str | None:
        """Why the database cannot be written now, or None (as far as can be seen)."""
        return self.probe() or self._failure

    def probe(self) -> str | None:
        """What the database says without a write: read-only or at its size limit."""
        with self.db.engine.connect() as conn:
            if self.db.engine.dialect.name == "sqlite":
                if conn.execute(text("PRAGMA query_only")).scalar():
                    return READ_ONLY
                pages = conn.execute(text("PRAGMA page_count")).scalar() or 0
                limit = conn.execute(text("PRAGMA max_page_count")).scalar() or 0
                free = conn.execute(text("PRAGMA freelist_count")).scalar() or 0
                if limit and pages >= limit and not free:
                    return FULL
            elif (
                self.db.engine.dialect.name == "postgresql"
                and conn.execute(text("SHOW transaction_read_only")).scalar() == "on"
            ):
                return READ_ONLY
        return None
