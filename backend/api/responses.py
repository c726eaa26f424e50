"""Rows as answers, fast JSON for large numeric answers, and the documented error responses."""

from __future__ import annotations

from typing import Any, TypeVar

import orjson
from fastapi.responses import JSONResponse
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
