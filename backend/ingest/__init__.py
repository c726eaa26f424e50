"""Ingestion: a pure function from uploaded bytes to validated episodes.

``ingest(data, meta)`` returns an :class:`IngestResult` or raises
:class:`IngestError` listing every problem found. No database, no files.
"""

from backend.ingest.types import IngestError, IngestResult, Problem, UploadMeta

__all__ = ["IngestError", "IngestResult", "Problem", "UploadMeta", "ingest", "preload"]


def ingest(data: bytes, meta: UploadMeta, *, sha256: str | None = None) -> IngestResult:
    """Parse, validate and segment one uploaded session file (``sha256``: its digest, if known)."""
    from backend.ingest.parse import ingest as _ingest

    return _ingest(data, meta, sha256=sha256)


def preload() -> None:
    """Import the parser and pandas now rather than in the first upload.

    ``import backend.ingest`` stays light for the commands that never parse; the web
    process calls this at start, so that a clinician's first upload does not wait
    0.5-0.7 s for the import and an upload's memory is the upload's own (the import
    holds ~30 MiB for the life of the process either way; docs/benchmarks.md).
    """
    import backend.ingest.parse  # noqa: F401
