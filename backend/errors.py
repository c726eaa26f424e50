"""Domain errors, the API's error type, and one renderer for every 4xx/5xx.

Use cases (services, recommendations, proposals, training, reports) raise a
:class:`DomainError`: :class:`NotFound`, :class:`Invalid` (naming the field),
:class:`NoData`, :class:`Conflict` or :class:`Busy`. They know nothing of HTTP;
the handler installed here maps each kind to its status (``DOMAIN_STATUS``).
Routes may raise :class:`ApiError`, which carries its status.

Every error answer has the shape ``{"errors": [{code, message, row?, column?}],
"request_id": ...}``; no stack trace ever reaches a client. A database that refuses
writes (full, read-only: ``backend.writable``) is a 503 naming the cause, not a 500.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Sequence
from contextvars import ContextVar
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import DBAPIError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import Send

from backend import writable
from backend.ingest.types import IngestError, Problem

log = logging.getLogger("exotune")
request_id_var: ContextVar[str] = ContextVar("request_id", default="-")
REQUEST_ID_KEY = "exotune.request_id"  # the request id, also kept in the ASGI scope


class ErrorResponse(BaseModel):
    """The documented shape of every 4xx and 5xx answer."""

    errors: list[Problem]
    request_id: str


class DomainError(Exception):
    """What a use case refuses, in words, with the field it is about (no HTTP status)."""

    code = "error"

    def __init__(self, message: str, *, column: str | None = None, code: str | None = None):
        super().__init__(message)
        self.message = message
        self.column = column
        if code is not None:
            self.code = code

    @property
    def problems(self) -> list[Problem]:
        return [Problem(code=self.code, message=self.message, column=self.column)]

    def as_http(self, headers: dict[str, str] | None = None) -> HTTPError:
        """As an HTTP exception, for code that lets only those through (``ApiError.as_http``)."""
        return HTTPError(domain_status(self), self.problems, headers)


class NotFound(DomainError):
    """The thing asked for does not exist (or the caller may not see it)."""

    code = "not_found"


class Invalid(DomainError):
    """A value that cannot be used; ``column`` names it."""

    code = "invalid"


class NoData(Invalid):
    """Nothing recorded yet to answer from."""

    code = "no_data"


class Conflict(DomainError):
    """The request clashes with what is stored (a duplicate, a stored setting that cannot
    be used, a state that forbids it)."""

    code = "conflict"


class Busy(DomainError):
    """Too much of this at once for one caller: try again after ``retry_after`` seconds."""

    code = "too_many_requests"

    def __init__(
        self,
        message: str,
        *,
        retry_after: int = 1,
        column: str | None = None,
        code: str | None = None,
    ):
        super().__init__(message, column=column, code=code)
        self.retry_after = int(retry_after)


#: The status each kind of domain error is answered with (the one place that maps them).
DOMAIN_STATUS: dict[type[DomainError], int] = {
    NotFound: 404,
    NoData: 422,
    Invalid: 422,
    Conflict: 409,
    Busy: 429,
}


def domain_status(exc: DomainError) -> int:
    """The HTTP status of ``exc``: its class's, else the nearest base class's."""
    for cls in type(exc).__mro__:
        if cls in DOMAIN_STATUS:
            return DOMAIN_STATUS[cls]
    return 400


class ApiError(Exception):
    """An error raised by a route, that knows its HTTP status."""

    def __init__(
        self,
        status: int,
        code: str,
        message: str,
        *,
        column: str | None = None,
        problems: list[Problem] | None = None,
        headers: dict[str, str] | None = None,
    ):
        self.status = status
        self.problems = problems or [Problem(code=code, message=message, column=column)]
        self.headers = headers  # e.g. Retry-After of a 429
        super().__init__(message)

    def as_http(self, headers: dict[str, str] | None = None) -> HTTPError:
        """The same error as an HTTP exception: what code that only lets HTTP exceptions
        through (FastAPI while it reads a body) passes on to the renderer unchanged."""
        return HTTPError(self.status, self.problems, headers)


class HTTPError(StarletteHTTPException):
    """An :class:`ApiError` carried as an HTTP exception (``ApiError.as_http``)."""

    def __init__(self, status: int, problems: list[Problem], headers: dict[str, str] | None = None):
        super().__init__(status, detail=problems[0].message, headers=headers)
        self.problems = problems


def not_found(what: str, ident: Any) -> NotFound:
    return NotFound(f"{what} {ident} does not exist")


def error_body(problems: list[Problem]) -> dict[str, Any]:
    return {"errors": [p.as_dict() for p in problems], "request_id": request_id_var.get()}


def error_response(
    status: int, problems: list[Problem], headers: dict[str, str] | None = None
) -> JSONResponse:
    return JSONResponse(error_body(problems), status_code=status, headers=headers)


async def send_error(
    send: Send, status: int, problems: list[Problem], headers: Sequence[tuple[bytes, bytes]] = ()
) -> None:
    """The error answer sent straight over ASGI, by middleware that answers without a route."""
    body = orjson.dumps(error_body(problems))
    start = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": [*start, *headers]})
    await send({"type": "http.response.body", "body": body})


def internal_error() -> Problem:
    """What a client learns of a 500: the request id to quote, nothing else."""
    return Problem("internal_error", f"internal error; quote request id {request_id_var.get()}")


_HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "too_large",
    415: "unsupported_media_type",
    422: "invalid",
    429: "too_many_requests",
    503: "unavailable",
}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return error_response(exc.status, exc.problems, headers=exc.headers)

    @app.exception_handler(DomainError)
    async def _domain_error(_: Request, exc: DomainError) -> JSONResponse:
        headers = {"retry-after": str(exc.retry_after)} if isinstance(exc, Busy) else None
        return error_response(domain_status(exc), exc.problems, headers=headers)

    @app.exception_handler(IngestError)
    async def _ingest_error(_: Request, exc: IngestError) -> JSONResponse:
        return error_response(exc.status, exc.problems)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        problems = []
        for e in exc.errors():
            loc = [str(x) for x in e.get("loc", ()) if x not in ("body", "query", "path", "header")]
            column = ".".join(loc) or None
            msg = e.get("msg", "invalid value")
            problems.append(
                Problem(
                    code="invalid", message=f"{column}: {msg}" if column else msg, column=column
                )
            )
        return error_response(422, problems)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = _HTTP_CODES.get(exc.status_code, "error")
        msg = exc.detail if isinstance(exc.detail, str) else code.replace("_", " ")
        problems = exc.problems if isinstance(exc, HTTPError) else [Problem(code=code, message=msg)]
        return error_response(exc.status_code, problems, headers=getattr(exc, "headers", None))

    @app.exception_handler(DBAPIError)
    async def _database(request: Request, exc: Exception) -> JSONResponse:
        why = writable.cause(exc)
        if why is None:
            return await _unhandled(request, exc)
        log.error("%s (request %s): %s", writable.message(why), request_id_var.get(), exc)
        health = getattr(request.app.state, "write_health", None)
        if health is not None:
            health.failed(why)
        return error_response(503, [Problem("database_unwritable", writable.message(why))])

    @app.exception_handler(Exception)
    async def _unhandled(request: Request, exc: Exception) -> JSONResponse:
        # Starlette runs this outside the middleware stack, where the request's context
        # variable is already reset: the id comes from the scope.
        rid = request.scope.get(REQUEST_ID_KEY) or request_id_var.get()
        log.exception("unhandled error (request %s)", rid, exc_info=exc)
        token = request_id_var.set(rid)
        try:
            return error_response(500, [internal_error()], headers={"x-request-id": rid})
        finally:
            request_id_var.reset(token)


def new_request_id() -> str:
    return uuid.uuid4().hex[:16]
