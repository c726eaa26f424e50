"""Back-off for failed sign-ins, per client address and per user name from that address.

The counts come from the audit log itself (every sign-in attempt is an entry),
so the limit holds across processes and machines sharing the database, survives
a restart, and needs no table or broker of its own.

Rule: count the failed attempts of the last ``WINDOW``: those of the user name
from the caller's address (only after its last successful sign-in from there),
and those of any name from the address. From ``USER_LIMIT`` (per name and
address) or ``ADDRESS_LIMIT`` (per address) failures on, the next attempt from
that address must wait ``FIRST_WAIT * 2 ** (n - limit)`` seconds after the last
failure (2, 4, 8, ... capped at ``MAX_WAIT``); earlier attempts get 429 with
``Retry-After`` and are not checked against the password at all (so a flood costs
no argon2 time).

Attempts still being checked count too, as failures made now: ``reserve`` counts
and takes its place in one step under a lock, before the password is checked, and
the place is given back once the attempt's audit entry is written (the entry then
counts). However many sign-ins arrive at once, at most the allowed number of
password checks run. The places are held by the web process (one: ``exotune
serve``); several web processes on one database would each let their own
parallel attempts through.

A user name alone is never throttled: failures from one address never lock out
the right password from another, so nobody can lock a known user out. Guessing
from many addresses is slowed by each address's limit and argon2's cost.
"""

from __future__ import annotations

import datetime as dt
import math
import threading
from collections import Counter
from collections.abc import Callable

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth.principal import as_utc
from backend.db import AuditRow, utcnow

ACTION = "login"
WINDOW = dt.timedelta(hours=1)
FIRST_WAIT = 2.0
MAX_WAIT = 15 * 60.0
USER_LIMIT = 5  # failures of one user name from one address
ADDRESS_LIMIT = 20  # failures of any names from one address


def _wait(n: int, limit: int) -> float:
    return 0.0 if n < limit else min(FIRST_WAIT * 2.0 ** (n - limit), MAX_WAIT)


def _failures(
    db: Session, since: dt.datetime, **where: str | None
) -> tuple[int, dt.datetime | None]:
    conds = [AuditRow.action == ACTION, AuditRow.outcome == "failure", AuditRow.at >= since]
    conds += [
        getattr(AuditRow, k) == v if v is not None else getattr(AuditRow, k).is_(None)
        for k, v in where.items()
    ]
    n, last = db.execute(select(func.count(), func.max(AuditRow.at)).where(*conds)).one()
    return int(n or 0), (as_utc(last) if last is not None else None)


#: one reservation at a time (held while the counts are queried)
_reserving = threading.Lock()
#: guards ``_pending``; held only to read or change it, never while waiting for the database
#: (``release`` runs on the event loop)
_counting = threading.Lock()
#: attempts being checked now, per (name, address) and per (None, address)
_pending: Counter[tuple[str | None, str | None]] = Counter()


def reserve(username: str, client: str | None, *, db: Session) -> tuple[int, Callable[[], None]]:
    """``(wait, release)``: wait > 0, refuse (429); else check the password, and call
    ``release`` once the attempt's audit entry is written (``AuditContext.after_write``).

    An attempt released between the counts' reading and the query is counted twice
    (once pending, once written): the safe side.
    """
    keys = [(username, client)] + ([(None, client)] if client else [])
    db.connection()  # the pool's connection first: never waited for while holding the lock
    with _reserving:
        with _counting:
            pending = [_pending[k] for k in keys]
        wait = retry_after(username, client, db=db, pending=pending)
        if wait:
            return wait, lambda: None
        with _counting:
            _pending.update(keys)
    released = False

    def release() -> None:
        nonlocal released
        with _counting:
            if not released:
                released = True
                _pending.subtract(keys)
                for k in keys:
                    if _pending[k] <= 0:
                        del _pending[k]

    return 0, release


def retry_after(
    username: str, client: str | None, *, db: Session, pending: list[int] | None = None
) -> int:
    """Seconds the caller must still wait before this sign-in is checked; 0: go ahead.

    ``pending``: attempts being checked now (name+address, address), counted as failures
    made now."""
    now = utcnow()
    since = now - WINDOW
    last_ok = db.scalar(
        select(func.max(AuditRow.at)).where(
            AuditRow.action == ACTION,
            AuditRow.outcome == "success",
            AuditRow.actor_name == username,
            AuditRow.client == client if client is not None else AuditRow.client.is_(None),
            AuditRow.at >= since,
        )
    )
    user_since = max(since, as_utc(last_ok)) if last_ok is not None else since
    checks = [(_failures(db, user_since, actor_name=username, client=client), USER_LIMIT)]
    if client:
        checks.append((_failures(db, since, client=client), ADDRESS_LIMIT))
    wait = 0.0
    for ((n, last), limit), busy in zip(checks, pending or [0] * len(checks), strict=True):
        if busy:
            n, last = n + busy, now
        if last is not None:
            wait = max(wait, (last + dt.timedelta(seconds=_wait(n, limit)) - now).total_seconds())
    return max(0, math.ceil(wait))
