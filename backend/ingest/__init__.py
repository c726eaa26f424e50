"""Ingestion: a pure function from uploaded bytes to validated episodes.

``ingest(data, meta)`` returns an :class:`IngestResult` or raises
:class:`IngestError` listing every problem found. No database, no files.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from backend.ingest.types import IngestError, IngestResult, Problem, UploadMeta

if TYPE_CHECKING:
    from backend.ingest.stream import BodyStream

__all__ = ["IngestError", "IngestResult", "Problem", "UploadMeta", "ingest"]


def ingest(
    data: bytes,
    meta: UploadMeta,
    *,
    sha256: str | None = None,
    stream: BodyStream | None = None,
) -> IngestResult:
    """Parse, validate and segment one uploaded session file (``sha256``: its digest, if
    known; ``stream``: its body as parsed while it arrived, ``backend.ingest.stream``)."""
    from backend.ingest.parse import ingest as _ingest

    return _ingest(data, meta, sha256=sha256, stream=stream)
