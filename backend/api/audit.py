"""The audit log, read-only (scope ``audit:read``: admins, and keys given it)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import MAX_ID, PageDep, SessionDep
from backend.api.responses import errors
from backend.auth import audit
from backend.auth.schemas import AuditOut
from backend.schemas import Page

router = APIRouter(prefix="/audit", tags=["audit"])


@router.get("", response_model=Page[AuditOut], responses=errors(422))
def list_audit(
    db: SessionDep,
    page: PageDep,
    patient: Annotated[int | None, Query(ge=1, le=MAX_ID, description="patient id")] = None,
    patient_code: Annotated[str | None, Query(max_length=64)] = None,
    actor: Annotated[
        str | None, Query(max_length=100, description="user:ID, key:ID, or a user or key name")
    ] = None,
    action: Annotated[
        str | None, Query(max_length=100, description="route name, e.g. get_traces")
    ] = None,
    since: Annotated[dt.datetime | None, Query(description="from this time on (inclusive)")] = None,
    until: Annotated[dt.datetime | None, Query(description="before this time")] = None,
) -> Page[AuditOut]:
    """Who read or changed what, when, with which outcome; newest first."""
    rows, total = audit.get_all(
        db=db,
        patient_id=patient,
        patient_code=patient_code,
        actor=actor,
        action=action,
        since=since,
        until=until,
        limit=page.limit,
        offset=page.offset,
    )
    return Page(items=[AuditOut.model_validate(e) for e in rows], total=total)
