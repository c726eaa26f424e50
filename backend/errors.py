"""One error type for business errors and one renderer for every 4xx/5xx.

Every error answer has the shape ``{"errors": [{code, message, row?, column?}],
"request_id": ...}``; no stack trace ever reaches a client.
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
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import Send

from backend.ingest.types import IngestError, Problem

log = logging.getLogger("exotune")
request_id_var: ContextVar[str] = ContextVar("request_id", default="-")
REQUEST_ID_KEY = "exotune.request_id"  # the request id, also kept in the ASGI scope


class ErrorResponse(BaseModel):
    """The documented shape of every 4xx and 5xx answer."""

    errors: list[Problem]
    request_id: str


class ApiError(Exception):
    """A business error that knows its HTTP status."""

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


def not_found(what: str, ident: Any) -> ApiError:
    return ApiError(404, "not_found", f"{what} {ident} does not exist")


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
}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return error_response(exc.status, exc.problems, headers=exc.headers)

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
        return error_response(
            exc.status_code,
            [Problem(code=code, message=msg)],
            headers=getattr(exc, "headers", None),
        )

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
