"""Ingestion: a pure function from uploaded bytes to validated episodes.

``ingest(data, meta)`` returns an :class:`IngestResult` or raises
:class:`IngestError` listing every problem found. No database, no files.
"""

from backend.ingest.types import IngestError, IngestResult, Problem, UploadMeta

__all__ = ["IngestError", "IngestResult", "Problem", "UploadMeta", "ingest"]


def ingest(data: bytes, meta: UploadMeta, *, sha256: str | None = None) -> IngestResult:
    """Parse, validate and segment one uploaded session file (``sha256``: its digest, if known)."""
    from backend.ingest.parse import ingest as _ingest

    return _ingest(data, meta, sha256=sha256)
