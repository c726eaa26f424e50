"""The FastAPI application: routers, middleware, error handlers, the static frontend."""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

import anyio
from fastapi import APIRouter, FastAPI, Request
from fastapi.routing import APIRoute
from sqlalchemy import text
from starlette.middleware.gzip import GZipMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend import __version__, writable
from backend.api import (
    analysis,
    apikeys,
    audit,
    auth,
    formats,
    jobs,
    models,
    objective,
    outcomes,
    patients,
    preferences,
    proposals,
    sessions,
    users,
)
from backend.api.deps import API_DEPENDENCIES, API_RESPONSES
from backend.api.report import router as report_router
from backend.asgi import HttpMiddleware
from backend.auth import guard
from backend.auth.scopes import UNMAPPED, Access, declare, required_scope
from backend.auth.setup import install_security
from backend.db import Database
from backend.errors import (
    REQUEST_ID_KEY,
    ApiError,
    DomainError,
    ErrorResponse,
    HTTPError,
    install_error_handlers,
    new_request_id,
    request_id_var,
    send_error,
)
from backend.ingest.types import Problem
from backend.schemas import Health
from backend.settings import Settings, get_settings
from backend.static import Frontend
from backend.writable import WriteHealth

log = logging.getLogger("exotune")
FRONTEND = Path(__file__).resolve().parent.parent / "frontend"
MULTIPART_SLACK = 64 * 1024  # form fields and boundaries around the file
BOUND_KEY = "x-max-body-bytes"  # an operation's body bound in the OpenAPI schema


class RequestContext(HttpMiddleware):
    """Request id in a context variable and a response header; one access-log line per request."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        rid = new_request_id()
        scope[REQUEST_ID_KEY] = rid  # for the 500 handler, which runs outside this middleware
        token = request_id_var.set(rid)
        start = time.perf_counter()
        status = [0]

        async def send_with_id(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
                dur = (time.perf_counter() - start) * 1000
                message.setdefault("headers", []).extend(
                    [
                        (b"x-request-id", rid.encode()),
                        (b"server-timing", f"app;dur={dur:.1f}".encode()),
                    ]
                )
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            log.info(
                "%s %s %s %.1fms rid=%s",
                scope["method"],
                scope["path"],
                status[0],
                (time.perf_counter() - start) * 1000,
                rid,
            )
            request_id_var.reset(token)


#: The bound of a JSON body, which FastAPI reads and parses whole before the route runs.
#: The largest any route takes (a patient's notes, a training config) is a few tens of KiB.
JSON_BODY_LIMIT = 1024 * 1024
_CLOSE = [(b"connection", b"close")]


def _content_length(scope: Scope) -> int | None:
    declared = dict(scope.get("headers", [])).get(b"content-length")
    return int(declared) if declared is not None and declared.isdigit() else None


def _too_large(limit: int, *, upload: bool) -> Problem:
    if upload:
        mb = (limit - MULTIPART_SLACK) // (1024 * 1024)
        return Problem(
            "too_large", f"the upload is larger than the limit of {mb} MB", column="file"
        )
    return Problem(
        "too_large", f"the request body is larger than this route's limit of {_mib(limit)} MiB"
    )


def _mib(n: int) -> str:
    return f"{n / 2**20:g}"


class BodyLimit(HttpMiddleware):
    """Bounds request bodies, and admits the caller before a route reads its body.

    Before routing, a body declared (``Content-Length``) larger than the largest bound
    (the upload limit) is refused at once (413). Then, at the route's first
    ``receive()`` (a JSON route's body is read before its dependencies run; the upload
    streams its body after them), before a byte of the body is taken:

    - a route with an access declaration (every guarded ``/api/v1`` route) admits the
      caller (``backend.auth.guard.admit``, which the guard dependency then finds
      done): no credentials, bad ones or a missing scope are a 401/403 unread;
    - the route's bound applies: ``JSON_BODY_LIMIT`` for a route with a body
      parameter (parsed whole), the upload limit for a route that streams its body
      itself. A declared length past it is a 413 at once; a body without a length
      (chunked) is counted as it arrives and refused as soon as it passes the bound.
    """

    def __init__(self, app: ASGIApp, limit: int):
        super().__init__(app)
        self.upload_limit = limit + MULTIPART_SLACK
        self.limit = max(self.upload_limit, JSON_BODY_LIMIT)

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        declared = _content_length(scope)
        if declared is not None and declared > self.limit:
            await send_error(send, 413, [_too_large(self.upload_limit, upload=True)], _CLOSE)
            return
        bound: int | None = None  # the route's, set at its first receive()
        received = 0

        async def gated_receive() -> Message:
            nonlocal bound, received
            if bound is None:
                bound = await self._open(scope, receive, send)
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > bound:
                    raise self._refusal(bound)
            return message

        await self.app(scope, gated_receive, send)

    async def _open(self, scope: Scope, receive: Receive, send: Send) -> int:
        """The route's bound, once its caller is admitted; raises the 401/403/413 instead."""
        route = scope.get("route")
        if isinstance(route, APIRoute) and required_scope(route) != UNMAPPED:
            try:
                await anyio.to_thread.run_sync(guard.admit, Request(scope, receive, send))
            except (ApiError, DomainError) as exc:  # inside FastAPI's body reading: as HTTP
                raise exc.as_http() from None
        streams = isinstance(route, APIRoute) and route.body_field is None
        bound = self.upload_limit if streams else JSON_BODY_LIMIT
        declared = _content_length(scope)
        if declared is not None and declared > bound:
            raise self._refusal(bound)
        return bound

    def _refusal(self, bound: int) -> HTTPError:
        p = _too_large(bound, upload=bound == self.upload_limit)
        return ApiError(413, p.code, p.message, column=p.column).as_http({"connection": "close"})


def documented_bounds(router: APIRouter) -> APIRouter:
    """Each route with a JSON body states its bound (``x-max-body-bytes``) and the 413."""
    for route in router.routes:
        if isinstance(route, APIRoute) and route.body_field is not None:
            route.openapi_extra = {**(route.openapi_extra or {}), BOUND_KEY: JSON_BODY_LIMIT}
            route.responses.setdefault(
                413,
                {
                    "model": ErrorResponse,
                    "description": f"The body is larger than {_mib(JSON_BODY_LIMIT)} MiB",
                },
            )
    return router


def summarised(router: APIRouter) -> APIRouter:
    """Each route's one-line docstring becomes its OpenAPI summary (set before inclusion,
    because included routers copy their routes)."""
    for route in router.routes:
        if isinstance(route, APIRoute) and route.endpoint.__doc__ and not route.summary:
            route.summary = route.endpoint.__doc__.strip().splitlines()[0]
    return router


def limit_torch_threads(n: int) -> None:
    """Requests share torch's one intra-op pool (proposals, policy): as many threads as a job.

    The web process does not import torch at start (it costs ~200 MB and seconds):
    ``OMP_NUM_THREADS`` makes its first import use ``n``; a torch already loaded is set now.
    """
    os.environ["OMP_NUM_THREADS"] = str(n)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(n)


def create_app(settings: Settings | None = None, db: Database | None = None) -> FastAPI:
    """Build the application for ``settings`` (the environment's by default)."""
    settings = settings or get_settings()
    settings.ensure_data_dir()
    limit_torch_threads(settings.torch_threads)
    app = FastAPI(
        title="exotune",
        version=__version__,
        summary="Threshold recommendations for MyoPro 2 elbow exoskeleton fitting, from recorded sessions.",
        openapi_url="/api/v1/openapi.json",
        docs_url=None,  # served offline under the CSP by backend.auth.web
        redoc_url=None,
        responses={
            500: {
                "model": ErrorResponse,
                "description": "Internal error (no details leave the server)",
            }
        },
    )
    app.state.settings = settings
    app.state.db = db or Database(settings.database_url)
    app.state.write_health = WriteHealth(app.state.db)  # backend.writable: 503s and health
    install_error_handlers(app)

    api = APIRouter(prefix="/api/v1", dependencies=API_DEPENDENCIES, responses=API_RESPONSES)
    # Each router with the scopes its routes need (backend/auth/scopes.py): reads, writes.
    for router, access in (
        (patients.router, Access("patients:read", "patients:write")),
        (sessions.router, Access("sessions:read", "sessions:write")),
        # traces and summaries read patient data
        (analysis.router, Access("patients:read", "patients:write")),
        # outcomes and ratings of recorded sessions
        (outcomes.router, Access("sessions:read", "sessions:write")),
        # what the patient felt of two recorded pairs: recorded with the sessions
        (preferences.router, Access("sessions:read", "sessions:write")),
        (jobs.router, Access("models:read", "models:write")),  # training makes models
        (models.router, Access("models:read", "models:write")),
        (models.recommendations_router, Access("recommendations:read", "models:write")),
        # the objective: read with the recommendations it shapes, set as a model write
        (objective.router, Access("recommendations:read", "models:write")),
        # computing thresholds from a model changes nothing: a read, though it is a POST
        (models.policy_router, Access("policy:read", "policy:read")),
        # what was set on the device: read with the recommendations, recorded as a patient write
        (models.applied_router, Access("recommendations:read", "patients:write")),
        # proposing what to record next computes and changes nothing: a read, though a POST
        (proposals.router, Access("recommendations:read", "recommendations:read")),
        # the fitting report and the FHIR export (GET only): the recommendations as a record
        (report_router, Access("recommendations:read", "models:write")),
        (auth.router, Access(None, None)),  # logout, me: any signed-in principal
        (users.router, Access("users:admin", "users:admin")),  # users and patient-access grants
        (apikeys.router, Access("keys:admin", "keys:admin")),
        (audit.router, Access("audit:read", "audit:read")),
        (formats.router, Access(None, None)),  # describes uploads; holds no data
    ):
        api.include_router(declare(documented_bounds(summarised(router)), access))

    @app.get("/api/v1/health", response_model=Health, tags=["health"])
    def health(request: Request) -> Health:
        """Liveness, database reachability and writability; needs no credentials."""
        with request.app.state.db.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        why = request.app.state.write_health.reason()
        return Health(
            status="degraded" if why else "ok",
            version=__version__,
            database=request.app.state.db.engine.dialect.name,
            reason=writable.message(why) if why else None,
        )

    app.include_router(api)
    # Public, without the guard: only sign-in (and health above).
    app.include_router(documented_bounds(summarised(auth.public_router)), prefix="/api/v1")

    app.include_router(Frontend(FRONTEND).router())  # `/` and `/static/...`, content-hashed

    install_security(app)  # first admin, audit middleware, security headers, /api/docs
    # Level 1: 5x faster than the default 9 on trace answers, for 10% more bytes.
    app.add_middleware(GZipMiddleware, minimum_size=1024, compresslevel=1)
    app.add_middleware(BodyLimit, limit=settings.max_upload_bytes)
    app.add_middleware(RequestContext)
    return app
