"""Rows as answers, fast JSON for large numeric answers, the documented error responses,
and the one ``Content-Disposition`` of every download, the download answer every file
route gives (``download``, ``download_responses``, ``csv_response``)."""

from __future__ import annotations

import re
import unicodedata
from typing import Any, TypeVar
from urllib.parse import quote

import orjson
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel

from backend.errors import ErrorResponse

M = TypeVar("M", bound=BaseModel)


def from_row(schema: type[M], row: object, **computed: Any) -> M:
    """``schema`` (``from_attributes``) read from ``row``, plus the fields the row has not.

    The one mapper from database rows to answers: every field is validated, the
    ``computed`` ones (counts, staleness, ...) taken from the keywords.
    """
    return schema.model_validate(_Overlay(row, computed))


class _Overlay:
    def __init__(self, row: object, computed: dict[str, Any]):
        self._row, self._computed = row, computed

    def __getattr__(self, name: str) -> Any:
        return self._computed[name] if name in self._computed else getattr(self._row, name)


class FastJSON(JSONResponse):
    """orjson with numpy support; NaN and inf become ``null`` (JSON has no NaN).

    A JSONResponse subclass so that OpenAPI documents the route's response_model
    (for other classes FastAPI documents a plain string).
    """

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS)


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries for the given error statuses, all in the one error shape."""
    text = {
        400: "Bad request",
        404: "Not found",
        409: "Conflict",
        413: "Upload too large",
        422: "Invalid input: every problem found",
        429: "Too many at once: try again after Retry-After seconds",
    }
    return {c: {"model": ErrorResponse, "description": text.get(c, "Error")} for c in codes}


#: Characters no file name should carry: path separators, Windows' reserved ones, controls.
_UNSAFE_IN_NAME = re.compile(r'[\\/:*?"<>|\x00-\x1f\x7f]+')


def content_disposition(stem: str, ext: str, *, inline: bool = False) -> str:
    """The ``Content-Disposition`` of a download named ``stem`` + ``.ext`` (RFC 6266).

    ``filename*=UTF-8''...`` carries the name as it is, percent-encoded (RFC 5987:
    a patient code ``患者-测试-001`` stays readable); ``filename=`` an ASCII fallback
    for old clients (accents dropped, other letters as ``_``). Path separators,
    quotes and controls become ``_`` in both; the stem is cut to 80 characters.
    """
    name = _UNSAFE_IN_NAME.sub("_", unicodedata.normalize("NFC", stem)).strip(" .")[:80]
    name = name or "download"
    bare = "".join(c for c in unicodedata.normalize("NFKD", name) if not unicodedata.combining(c))
    fallback = re.sub(r"[^A-Za-z0-9._-]+", "_", bare)
    utf8 = quote(f"{name}.{ext}", safe="!#$&+-.^_`|~")
    kind = "inline" if inline else "attachment"
    return f"{kind}; filename=\"{fallback}.{ext}\"; filename*=UTF-8''{utf8}"


def download(
    body: bytes | str, name: str, ext: str, media_type: str, *, sha256: str | None = None
) -> Response:
    """A download named ``name.ext`` (``content_disposition``: readable, with an ASCII
    fallback); ``sha256``: the body's digest, sent as ``X-Content-SHA256``."""
    headers = {"Content-Disposition": content_disposition(name, ext)}
    if sha256 is not None:
        headers["X-Content-SHA256"] = sha256
    return Response(body, media_type=media_type, headers=headers)


def download_responses(media_type: str, description: str) -> dict[int | str, dict[str, Any]]:
    """A download route's documented answers: the file as ``media_type``, or 404/422."""
    return {200: {"content": {media_type: {}}, "description": description}, **errors(404, 422)}


def csv_response(text: str, name: str) -> Response:
    """A CSV download named ``name``."""
    return download(text, name, "csv", "text/csv; charset=utf-8")
