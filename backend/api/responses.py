"""Fast JSON for large numeric answers, and the documented error responses."""

from __future__ import annotations

from typing import Any

import orjson
from fastapi.responses import JSONResponse

from backend.errors import ErrorResponse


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
    }
    return {c: {"model": ErrorResponse, "description": text.get(c, "Error")} for c in codes}
