"""Dependencies shared by the routes: database session, validators, the router guard."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterator
from operator import attrgetter
from typing import Annotated, TypeVar

from fastapi import Depends, Path, Query, Request, Security
from fastapi.security import APIKeyCookie, APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from backend import rows
from backend.auth import access, guard
from backend.auth.principal import COOKIE
from backend.db import EpisodeRow, JobRow, ModelRow, PatientRow, SessionRow
from backend.errors import ErrorResponse
from backend.schemas import MAX_ID
from backend.settings import Settings

R = TypeVar("R")


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


def get_db(request: Request) -> Iterator[Session]:
    """One session per request: committed when the route returns, rolled back on error.

    It carries the request's principal (patient visibility, creator access) and audit.
    """
    with request.app.state.db.session() as s:
        access.bind(
            s, getattr(request.state, "principal", None), getattr(request.state, "audit", None)
        )
        yield s


# scope="function": committed before the response is sent, so a client that gets a 201
# (or a sign-out, a revoked key) and calls again at once sees it; and the audit entry,
# written as the response starts, does not wait for this transaction's SQLite lock.
SessionDep = Annotated[Session, Depends(get_db, scope="function")]
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def resolver(table: type[R], param: str) -> Callable[..., R]:
    """The dependency behind ``PatientDep``, ``JobDep``, ...: the row a path id names.

    It declares the path parameter ``param`` (an id: 422 when out of range), loads the
    row of ``table`` (404 when missing) and refuses it like a missing one unless the
    caller may see its patient. Patient access is decided in one place,
    ``backend.auth.guard.authorize_patient``, which also puts the patient on the
    request's audit entry. Which column names a row's patient is
    ``guard.PATH_OBJECTS``, which also names it on a refusal before the lookup.
    """
    what = param.removesuffix("_id")
    known, column = guard.PATH_OBJECTS[param]
    assert known is table, (param, table)
    patient_of: Callable[[R], int] = attrgetter(column.key)

    def resolve(request: Request, db: Session, **path: int) -> R:
        row = rows.get_or_404(table, path[param], what, db=db)
        guard.authorize_patient(request, patient_of(row), db=db)
        return row

    # FastAPI reads a dependency's parameters from its signature: this one names the path id.
    kw = inspect.Parameter.KEYWORD_ONLY
    resolve.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [
            inspect.Parameter(param, kw, annotation=IdPath),
            inspect.Parameter("request", kw, annotation=Request),
            inspect.Parameter("db", kw, annotation=SessionDep),
        ]
    )
    resolve.__name__ = resolve.__qualname__ = f"valid_{what}"
    return resolve


PatientDep = Annotated[PatientRow, Depends(resolver(PatientRow, "patient_id"))]
SessionRecordDep = Annotated[SessionRow, Depends(resolver(SessionRow, "session_id"))]
EpisodeDep = Annotated[EpisodeRow, Depends(resolver(EpisodeRow, "episode_id"))]
JobDep = Annotated[JobRow, Depends(resolver(JobRow, "job_id"))]
ModelDep = Annotated[ModelRow, Depends(resolver(ModelRow, "model_id"))]


class PageParams:
    def __init__(
        self,
        limit: Annotated[int, Query(ge=1, le=500)] = 50,
        offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
    ):
        self.limit = limit
        self.offset = offset


PageDep = Annotated[PageParams, Depends()]


# Declared for the OpenAPI schema (and Swagger UI's "Authorize"); guard.admit reads the headers.
_BEARER = HTTPBearer(auto_error=False, description="a sign-in's access_token, or an API key")
_API_KEY = APIKeyHeader(name="X-API-Key", auto_error=False, description="an API key")
_COOKIE = APIKeyCookie(
    name=COOKIE,
    auto_error=False,
    description="set by POST /auth/login; unsafe methods also need the X-CSRF-Token header",
)


def api_guard(
    request: Request,
    _bearer: Annotated[HTTPAuthorizationCredentials | None, Security(_BEARER)],
    _key: Annotated[str | None, Security(_API_KEY)],
    _cookie: Annotated[str | None, Security(_COOKIE)],
) -> None:
    """The one guard every ``/api/v1`` router runs: a principal, CSRF, the route's scope, audit.

    Sets ``request.state.principal`` (``backend.auth.principal.Principal``) or
    answers 401 (no or bad credentials) or 403 (CSRF, scope); see ``backend/auth/guard.py``.
    """
    guard.admit(request)


UNWRITABLE = "The database cannot be written (disk full, read-only): the answer names the cause"
#: Every /api/v1 router is included with these dependencies, so the guard lives in one place.
API_DEPENDENCIES = [Depends(api_guard)]
#: ... and these answers, documented once for every guarded route.
API_RESPONSES: dict[int | str, dict] = {
    401: {"model": ErrorResponse, "description": "No credentials, or a bad, ended or revoked one"},
    403: {"model": ErrorResponse, "description": "Missing scope, or missing CSRF token"},
    503: {"model": ErrorResponse, "description": UNWRITABLE},
}
