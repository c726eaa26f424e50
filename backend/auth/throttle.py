"""Back-off for failed sign-ins, per user name and per client address.

The counts come from the audit log itself (every sign-in attempt is an entry),
so the limit holds across processes and machines sharing the database, survives
a restart, and needs no table or broker of its own.

Rule: count the failed attempts of the last ``WINDOW`` (for a user name: only
those after its last successful sign-in). From ``limit`` failures on, the next
attempt must wait ``2 ** (n - limit + 1)`` seconds after the last failure (2, 4,
8, ... capped at ``MAX_WAIT``); earlier attempts get 429 with ``Retry-After`` and
are not checked against the password at all (so a flood costs no argon2 time).
"""

from __future__ import annotations

import datetime as dt
import math

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth.principal import as_utc
from backend.db import AuditEntry, utcnow

ACTION = "login"
WINDOW = dt.timedelta(hours=1)
MAX_WAIT = 15 * 60.0
USER_LIMIT = 5
ADDRESS_LIMIT = 20


def _wait(n: int, limit: int) -> float:
    return 0.0 if n < limit else min(2.0 ** (n - limit + 1), MAX_WAIT)


def _failures(db: Session, since: dt.datetime, **where: str) -> tuple[int, dt.datetime | None]:
    conds = [AuditEntry.action == ACTION, AuditEntry.outcome == "failure", AuditEntry.at >= since]
    conds += [getattr(AuditEntry, k) == v for k, v in where.items()]
    n, last = db.execute(select(func.count(), func.max(AuditEntry.at)).where(*conds)).one()
    return int(n or 0), (as_utc(last) if last is not None else None)


def retry_after(username: str, client: str | None, *, db: Session) -> int:
    """Seconds the caller must still wait before this sign-in is checked; 0: go ahead."""
    now = utcnow()
    since = now - WINDOW
    last_ok = db.scalar(
        select(func.max(AuditEntry.at)).where(
            AuditEntry.action == ACTION,
            AuditEntry.outcome == "success",
            AuditEntry.actor_name == username,
            AuditEntry.at >= since,
        )
    )
    user_since = max(since, as_utc(last_ok)) if last_ok is not None else since
    checks = [(_failures(db, user_since, actor_name=username), USER_LIMIT)]
    if client:
        checks.append((_failures(db, since, client=client), ADDRESS_LIMIT))
    wait = 0.0
    for (n, last), limit in checks:
        if last is not None:
            wait = max(wait, (last + dt.timedelta(seconds=_wait(n, limit)) - now).total_seconds())
    return max(0, math.ceil(wait))
