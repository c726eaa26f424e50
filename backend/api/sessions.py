"""Sessions: upload (multipart), list, read, export, raw bytes, delete; episode samples."""

from __future__ import annotations

import datetime as dt
from functools import partial
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError
from sqlalchemy.orm import Session

from backend import sessions
from backend.api.deps import (
    EpisodeDep,
    PageDep,
    PatientDep,
    SessionDep,
    SessionRecordDep,
    SettingsDep,
)
from backend.api.responses import FastJSON, download, download_responses, errors
from backend.api.upload import read_multipart
from backend.errors import ApiError
from backend.ingest import UploadMeta
from backend.labels import check_task
from backend.memory import release_free_memory
from backend.schemas import DeviceSide, DuplicateUpload, Page, Samples, SessionOut

router = APIRouter(tags=["sessions"])


def _task_or_none(v: str | None) -> str | None:
    """The upload's task label (``backend.labels``); blank means none."""
    return check_task(v) if v and v.strip() else None


class UploadForm(BaseModel):
    """The upload's text fields (the file part is ``file``)."""

    model_config = ConfigDict(extra="ignore")

    task: Annotated[
        str | None,
        Field(max_length=64, description="required unless the file has a task column"),
        AfterValidator(_task_or_none),
    ] = None
    biceps_threshold: float | None = Field(
        None,
        ge=0,
        le=100,
        description="device units 0-100; required when the file has no threshold columns",
    )
    triceps_threshold: float | None = Field(
        None,
        ge=0,
        le=100,
        description="device units 0-100; required when the file has no threshold columns",
    )
    recorded_at: dt.date | None = None
    device_side: DeviceSide | None = None
    notes: str | None = Field(None, max_length=10_000)
    on_bad_rows: Literal["strict", "skip"] = Field(
        "strict",
        description="damaged rows (wrong field count, unreadable values): refuse the file "
        "naming each (strict), or leave them out with a warning, at most 1% of the rows (skip)",
    )


def _form_schema() -> dict[str, Any]:
    schema = UploadForm.model_json_schema()
    schema["properties"] = {
        "file": {
            "type": "string",
            "format": "binary",
            "description": "session CSV: canonical, research model-data or raw stream log",
        },
        **schema["properties"],
    }
    schema["required"] = ["file"]
    return {
        "requestBody": {
            "required": True,
            "content": {"multipart/form-data": {"schema": schema}},
        }
    }


def _parse_form(fields: dict[str, str]) -> UploadForm:
    try:
        return UploadForm.model_validate({k: v for k, v in fields.items() if v != ""})
    except ValidationError as e:
        raise RequestValidationError(e.errors()) from None


def _import_and_answer(*args: Any, db: Session, **kwargs: Any) -> tuple[SessionOut, bool]:
    """``sessions.import_session``, then the session's answer: ``(answer, duplicate)``."""
    s, duplicate = sessions.import_session(*args, db=db, **kwargs)
    return sessions.session_answer(s, db=db), duplicate


@router.post(
    "/patients/{patient_id}/sessions",
    status_code=status.HTTP_201_CREATED,
    response_model=SessionOut,
    responses={
        200: {
            "model": DuplicateUpload,
            "description": "The patient already has this file, or this recording from "
            "another file: nothing is stored",
        },
        **errors(404, 413, 422),
    },
    openapi_extra=_form_schema(),
)
async def upload_session(
    request: Request,
    patient: PatientDep,
    db: SessionDep,
    settings: SettingsDep,
):
    """Upload a session file: validated, split into episodes and stored in one transaction.

    No body parameters: the guard and the patient lookup run before the body is
    read, which then streams into memory once, checked as it arrives (upload.py).
    """
    body = await read_multipart(request, limit=settings.max_upload_bytes)
    form = _parse_form(body.fields)
    if body.content is None:
        raise ApiError(422, "invalid", "file: the form has no file part", column="file")
    # the task stripped and checked by the form (backend.labels); blank is None
    meta = UploadMeta.given(form, min_episode_s=settings.min_episode_s)
    sha256 = body.sha256
    try:
        # the answer is read in the same worker thread: a 1,000-episode answer is tens of
        # milliseconds of queries and decoding that the event loop does not wait for
        answer, duplicate = await run_in_threadpool(
            partial(
                _import_and_answer,
                patient,
                body.filename,
                body.content,
                meta,
                db=db,
                sha256=sha256,
                recorded_at=form.recorded_at,
                device_side=form.device_side,
                notes=form.notes,
            )
        )  # raises IngestError (422) listing every problem
    finally:
        del body  # the file's bytes, freed before the memory is handed back
        release_free_memory()
    if not duplicate:
        return answer
    same: Literal["file", "recording"] = "file" if answer.sha256 == sha256 else "recording"
    out = DuplicateUpload(duplicate=True, same=same, session=answer)
    return JSONResponse(out.model_dump(mode="json"), status_code=200)


@router.get(
    "/patients/{patient_id}/sessions", response_model=Page[SessionOut], responses=errors(404, 422)
)
def list_sessions(patient: PatientDep, db: SessionDep, page: PageDep) -> Page[SessionOut]:
    """List a patient's sessions, newest first, with their episodes."""
    rows, total = sessions.get_all_sessions(patient, db=db, limit=page.limit, offset=page.offset)
    return Page(items=[SessionOut.model_validate(s) for s in rows], total=total)


@router.get("/sessions/{session_id}", response_model=SessionOut, responses=errors(404, 422))
def get_session(session: SessionRecordDep, db: SessionDep) -> SessionOut:
    """Read one session with its episodes and warnings."""
    return sessions.session_answer(session, db=db)


@router.delete(
    "/sessions/{session_id}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404, 422)
)
def delete_session(session: SessionRecordDep, db: SessionDep) -> Response:
    """Delete a session, its episodes and its stored file."""
    sessions.delete_session(session, db=db)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get(
    "/sessions/{session_id}/export",
    response_class=Response,
    responses=download_responses("text/csv", "canonical CSV"),
)
def export_session(session: SessionRecordDep, db: SessionDep) -> Response:
    """The session's episodes as a canonical CSV (no identifiers, no raw extras)."""
    return download(sessions.export_csv(session, db=db), f"session-{session.id}", "csv", "text/csv")


@router.get(
    "/sessions/{session_id}/raw",
    response_class=Response,
    responses=download_responses("application/octet-stream", "the uploaded bytes"),
)
def raw_session(session: SessionRecordDep, db: SessionDep) -> Response:
    """The uploaded bytes exactly as received."""
    return download(
        sessions.raw_file(session, db=db),
        f"session-{session.id}-raw",
        "csv",
        "application/octet-stream",
        sha256=session.sha256,
    )


@router.get(
    "/episodes/{episode_id}/samples",
    response_model=Samples,
    response_class=FastJSON,
    responses=errors(404, 422),
)
def episode_samples(episode: EpisodeDep, db: SessionDep) -> FastJSON:
    """One episode's time series (time from 0 s, angle in degrees, efforts 0-100)."""
    return FastJSON(sessions.episode_arrays(episode, db=db))
