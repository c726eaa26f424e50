"""The router guard's logic: authenticate, check CSRF and the route's scope, open the audit.

``backend.api.deps.api_guard`` calls :func:`admit` for every ``/api/v1`` route but
health and login (``backend.app.BodyLimit`` calls it first for a route that reads a body). Authentication runs on its own short database session, so that a
row touched here (last seen, an expired sign-in ended) is committed whatever the
route does, and SQLite's write lock is not held for the route's whole duration.
A database that refuses writes (``backend.writable``) leaves those touches unstored:
bearer tokens and API keys still read.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import HTTPException, Request
from sqlalchemy import select
from sqlalchemy.exc import DBAPIError

from backend import writable
from backend.auth import access, tokens
from backend.auth.audit import STATE_KEY, AuditContext, resource_of
from backend.auth.principal import (
    CSRF_HEADER,
    AuthFailure,
    Principal,
    authenticate,
    credentials,
)
from backend.auth.scopes import UNMAPPED, required_scope
from backend.db import EpisodeRow, JobRow, ModelRow, PatientRow, SessionRow
from backend.errors import ApiError, not_found
from backend.schemas import MAX_ID

log = logging.getLogger("exotune")
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
WWW_AUTHENTICATE = {"WWW-Authenticate": 'Bearer realm="exotune"'}


def client_of(request: Request) -> str | None:
    return request.client.host[:64] if request.client else None


def unauthorized(message: str) -> HTTPException:
    return HTTPException(401, detail=message, headers=WWW_AUTHENTICATE)


def server_secret(request: Request) -> str:
    secret = getattr(request.app.state, "secret_key", None)
    if secret is None:
        secret = request.app.state.secret_key = request.app.state.settings.resolved_secret_key()
    return secret


ADMITTED = "admitted"  # request.state: the principal, once admit has let it through


def admit(request: Request) -> Principal:
    """The request's principal, or 401/403. Leaves ``request.state.audit`` for the middleware.

    Runs once per request: ``backend.app.BodyLimit`` calls it before a route's body is
    read, the guard dependency (``deps.api_guard``) then finds it done.
    """
    done: Principal | None = getattr(request.state, ADMITTED, None)
    if done is not None:
        return done
    route = request.scope.get("route")
    ctx = AuditContext(
        action=getattr(route, "name", None) or "unknown",
        method=request.method,
        path=request.url.path,
        resource=resource_of(request.path_params),
        client=client_of(request),
    )
    _path_patient(request, ctx)
    try:
        creds = credentials(request.headers, request.cookies)  # type: ignore[arg-type]
    except AuthFailure as exc:
        setattr(request.state, STATE_KEY, ctx)
        raise unauthorized(exc.message) from None
    if creds is None:  # not audited: no one to name, and the access log has the request id
        raise unauthorized("sign in (POST /api/v1/auth/login) or send an API key")
    kind, secret = creds
    failure: AuthFailure | None = None
    try:
        with request.app.state.db.session() as s:
            try:
                principal = authenticate(kind, secret, db=s, settings=request.app.state.settings)
            except AuthFailure as exc:
                failure = exc  # committed: an expired sign-in is marked ended
    except DBAPIError as exc:  # the touch (last seen, ended) could not be stored
        why = writable.cause(exc)
        if why is None:
            raise
        log.warning("sign-in state not stored (%s): %s", writable.message(why), exc)
    setattr(request.state, STATE_KEY, ctx)
    if failure is not None:
        raise unauthorized(failure.message)
    ctx.set_principal(principal)
    request.state.principal = principal

    if principal.via == "cookie" and request.method not in SAFE_METHODS:
        sent = request.headers.get(CSRF_HEADER)
        expected = tokens.csrf_token(server_secret(request), principal.token or "")
        if not sent or not tokens.same(sent, expected):
            raise ApiError(
                403,
                "csrf_failed",
                f"a signed-in browser request that changes something needs the {CSRF_HEADER} "
                "header with the csrf_token of the sign-in",
            )
    needed = required_scope(route) if route is not None else UNMAPPED
    if needed == UNMAPPED:
        raise ApiError(403, "forbidden", "this route has no access rule; nobody may call it")
    if needed is not None and needed not in principal.scopes:
        raise ApiError(403, "forbidden", f"this needs the scope {needed}")
    setattr(request.state, ADMITTED, principal)
    return principal


#: The path ids that name one patient's object: its table and the column naming the patient.
#: ``backend.api.deps.resolver`` resolves these; here they name the patient on an entry.
PATH_OBJECTS: dict[str, tuple[type[Any], Any]] = {
    "patient_id": (PatientRow, PatientRow.id),
    "session_id": (SessionRow, SessionRow.patient_id),
    "episode_id": (EpisodeRow, EpisodeRow.patient_id),
    "job_id": (JobRow, JobRow.patient_id),
    "model_id": (ModelRow, ModelRow.patient_id),
}


def _path_patient(request: Request, ctx: AuditContext) -> None:
    """A route whose path names a patient or one of its objects (session, episode, job,
    model) names that patient on its entry, refusals (401, 403) included."""
    for param, (table, patient_col) in PATH_OBJECTS.items():
        raw = request.path_params.get(param)
        try:
            ident = int(raw) if raw is not None else 0
        except (TypeError, ValueError):
            continue
        if not 1 <= ident <= MAX_ID:
            continue  # not a valid id: the route answers 422
        owner = select(patient_col).where(table.id == ident).scalar_subquery()
        with request.app.state.db.session() as s:
            row = s.execute(
                select(PatientRow.id, PatientRow.code).where(PatientRow.id == owner)
            ).first()
        if row is not None:  # an object that does not exist is named by the path alone
            ctx.add_patient(row.id, row.code)


def authorize_patient(request: Request, patient_id: int, *, db) -> None:  # noqa: ANN001
    """Record the patient on the audit entry; refuse one the caller may not see like a missing one."""
    principal: Principal | None = getattr(request.state, "principal", None)
    ctx: AuditContext | None = getattr(request.state, STATE_KEY, None)
    patient = db.get(PatientRow, patient_id)
    code = patient.code if patient is not None else None
    allowed = access.may_see(principal, patient_id, db=db)
    if ctx is not None:
        ctx.add_patient(patient_id, code)
        ctx.refused = ctx.refused or not allowed
    if not allowed:
        for name in ("episode_id", "session_id", "job_id", "model_id", "patient_id"):
            if name in request.path_params:
                raise not_found(name[:-3], request.path_params[name])
        raise not_found("patient", patient_id)
