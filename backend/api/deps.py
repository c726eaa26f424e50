"""Dependencies shared by the routes: database session, validators, the router guard."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Path, Query, Request
from sqlalchemy.orm import Session

from backend import services
from backend.db import Database, Episode, Patient, SessionRecord
from backend.settings import Settings


def get_database(request: Request) -> Database:
    return request.app.state.db


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


def get_db(request: Request) -> Iterator[Session]:
    """One session per request: committed when the route returns, rolled back on error."""
    with request.app.state.db.session() as s:
        yield s


SessionDep = Annotated[Session, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def valid_patient(patient_id: Annotated[int, Path(ge=1)], db: SessionDep) -> Patient:
    return services.get_patient(patient_id, db=db)


def valid_session(session_id: Annotated[int, Path(ge=1)], db: SessionDep) -> SessionRecord:
    return services.get_session(session_id, db=db)


def valid_episode(episode_id: Annotated[int, Path(ge=1)], db: SessionDep) -> Episode:
    return services.get_episode(episode_id, db=db)


PatientDep = Annotated[Patient, Depends(valid_patient)]
SessionRecordDep = Annotated[SessionRecord, Depends(valid_session)]
EpisodeDep = Annotated[Episode, Depends(valid_episode)]


class PageParams:
    def __init__(
        self,
        limit: Annotated[int, Query(ge=1, le=500)] = 50,
        offset: Annotated[int, Query(ge=0)] = 0,
    ):
        self.limit = limit
        self.offset = offset


PageDep = Annotated[PageParams, Depends()]


def api_guard(request: Request) -> None:
    """The one guard every ``/api/v1`` router runs (sign-in and keys plug in here).

    Until authentication lands (issue 5), it admits every caller; ``serve``
    therefore binds to 127.0.0.1 by default.
    """
    request.state.principal = None


#: Every /api/v1 router is included with these dependencies, so the guard lives in one place.
API_DEPENDENCIES = [Depends(api_guard)]
