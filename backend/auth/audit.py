"""The append-only audit log, written for every request the guard admitted or refused.

How it stays systematic: the router guard (``backend.api.deps.api_guard``) puts an
``AuditContext`` on the request with the route's name as the action;
``authorize_patient`` adds the patients the request touched (or was refused);
creating a patient adds it through an ORM hook. ``AuditMiddleware`` then writes
the entries with the response status, before the response leaves, on its own
database session (so a rolled-back request is still recorded). If the entry cannot
be written the client gets a 500 instead of the data: no unrecorded reads; but when
the database refuses every write (disk full, read-only: ``backend.writable``) the
entry is written to the log instead and the answer goes out, so that reads go on.
A route added later is covered because it sits behind the guard; nothing per route.

One entry per patient touched (one with no patient when none was). Secrets never
enter the log: actors are ids and names.
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import anyio
from sqlalchemy import event, select
from sqlalchemy.orm import Session
from starlette.types import Message, Receive, Scope, Send

from backend import rows, writable
from backend.asgi import HttpMiddleware
from backend.auth.principal import Principal
from backend.db import AuditRow, Database
from backend.errors import internal_error, request_id_var, send_error

log = logging.getLogger("exotune.audit")
STATE_KEY = "audit"


@dataclass
class AuditContext:
    action: str
    method: str
    path: str
    resource: str | None = None
    actor_type: str = "anonymous"
    actor_id: int | None = None
    actor_name: str | None = None
    client: str | None = None
    patients: dict[int, str | None] = field(default_factory=dict)
    refused: bool = False  # a patient was refused (answered like a missing one)
    outcome: str | None = None  # set explicitly by sign-in; else derived from the status
    #: called once the entries are written (or failed to be): the sign-in throttle's release
    after_write: list[Callable[[], None]] = field(default_factory=list)

    def set_principal(self, p: Principal) -> None:
        self.actor_type, self.actor_id, self.actor_name = p.kind, p.id, p.name

    def add_patient(self, patient_id: int, code: str | None) -> None:
        self.patients.setdefault(patient_id, code)


def resource_of(path_params: dict[str, Any]) -> str | None:
    """``session:12`` from the route's last ``*_id`` path parameter."""
    ids = [(k[:-3], v) for k, v in path_params.items() if k.endswith("_id")]
    return f"{ids[-1][0]}:{ids[-1][1]}"[:100] if ids else None


def outcome_of(status: int, ctx: AuditContext) -> str:
    if ctx.outcome:
        return ctx.outcome
    if ctx.refused or status in (401, 403):
        return "denied"
    if status == 429:
        return "throttled"
    return "success" if status < 400 else "failure"


def entries(ctx: AuditContext, status: int, request_id: str) -> list[AuditRow]:
    base = {
        "request_id": request_id,
        "actor_type": ctx.actor_type,
        "actor_id": ctx.actor_id,
        "actor_name": (ctx.actor_name or None) and ctx.actor_name[:100],
        "action": ctx.action[:100],
        "method": ctx.method,
        "path": ctx.path[:255],
        "resource": ctx.resource,
        "status": status,
        "outcome": outcome_of(status, ctx),
        "client": ctx.client,
    }
    patients: list[tuple[int | None, str | None]] = [*ctx.patients.items()] or [(None, None)]
    return [AuditRow(**base, patient_id=pid, patient_code=code) for pid, code in patients]


def _as_line(ctx: AuditContext, status: int, request_id: str) -> str:
    """The entries as one log line (what could not be stored)."""
    return "; ".join(
        f"{e.request_id} {e.actor_type}:{e.actor_id} {e.actor_name} {e.action} {e.method} "
        f"{e.path} patient={e.patient_id} status={e.status} {e.outcome} client={e.client}"
        for e in entries(ctx, status, request_id)
    )


def write(db: Database, ctx: AuditContext, status: int, request_id: str) -> None:
    with db.session() as s:
        s.add_all(entries(ctx, status, request_id))


class AuditMiddleware(HttpMiddleware):
    """Writes the request's audit entries when its status is known, before the answer leaves.

    The route's transaction has committed by then (``SessionDep`` has function
    scope). If the entry cannot be written, the client gets a 500 instead of the
    answer: patient data does not leave unrecorded; unless the database refuses all
    writes (full, read-only), when the entry is logged instead. A route that raised
    before answering is recorded as 500.
    """

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        state = scope.setdefault("state", {})
        recorded = failed = False

        async def record(status: int) -> bool:
            nonlocal recorded
            recorded = True
            ctx: AuditContext | None = state.get(STATE_KEY)
            if ctx is None:
                return True
            rid = request_id_var.get()
            try:
                await anyio.to_thread.run_sync(write, scope["app"].state.db, ctx, status, rid)
            except Exception as exc:  # noqa: BLE001 - refuse to answer what was not recorded
                why = writable.cause(exc)
                if why is None:
                    log.exception("audit entry NOT written (request %s)", rid)
                    return False
                # the database refuses every write: the entry goes to the log instead
                log.error(
                    "audit entry NOT written (%s), logged: %s", why, _as_line(ctx, status, rid)
                )
                health = getattr(scope["app"].state, "write_health", None)
                if health is not None:
                    health.failed(why)
            finally:
                for done in ctx.after_write:
                    done()
            return True

        async def audited_send(message: Message) -> None:
            nonlocal failed
            if failed:
                return
            start = message["type"] == "http.response.start" and not recorded
            if start and not await record(message["status"]):
                failed = True
                await send_error(send, 500, [internal_error()])
                return
            await send(message)

        try:
            await self.app(scope, receive, audited_send)
        finally:
            if not recorded:  # raised before answering: the error middleware answers 500
                await record(500)


# --- append-only ---------------------------------------------------------------------------


def _refuse_changes(session: Session, _ctx: Any, _instances: Any) -> None:
    for obj in (*session.dirty, *session.deleted):
        if isinstance(obj, AuditRow):
            raise PermissionError("audit entries are append-only")


def install() -> None:
    if not event.contains(Session, "before_flush", _refuse_changes):
        event.listen(Session, "before_flush", _refuse_changes)


# --- reading -------------------------------------------------------------------------------


def get_all(
    *,
    db: Session,
    patient_id: int | None = None,
    patient_code: str | None = None,
    actor: str | None = None,
    action: str | None = None,
    since: dt.datetime | None = None,
    until: dt.datetime | None = None,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[AuditRow], int]:
    """Entries matching every filter given, newest first. ``actor``: ``user:3``, ``key:2`` or a name."""
    stmt = select(AuditRow)
    if patient_id is not None:
        stmt = stmt.where(AuditRow.patient_id == patient_id)
    if patient_code is not None:
        stmt = stmt.where(AuditRow.patient_code == patient_code)
    if actor:
        kind, _, ident = actor.partition(":")
        if kind in ("user", "key", "anonymous") and ident.isdigit():
            stmt = stmt.where(AuditRow.actor_type == kind, AuditRow.actor_id == int(ident))
        else:
            stmt = stmt.where(AuditRow.actor_name == actor)
    if action:
        stmt = stmt.where(AuditRow.action == action)
    if since is not None:
        stmt = stmt.where(AuditRow.at >= _utc(since))
    if until is not None:
        stmt = stmt.where(AuditRow.at < _utc(until))
    return rows.page(
        stmt, AuditRow.at.desc(), AuditRow.id.desc(), db=db, limit=limit, offset=offset
    )


def _utc(t: dt.datetime) -> dt.datetime:
    """Aware -> UTC; naive is taken as UTC (every stored time is UTC)."""
    return t.astimezone(dt.UTC) if t.tzinfo is not None else t.replace(tzinfo=dt.UTC)
