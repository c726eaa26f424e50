"""Shapes of ingestion: problems, upload metadata, the result. No I/O here.

Episodes are :class:`models.episode.Episode`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from models.episode import Episode


@dataclass(frozen=True)
class Problem:
    """One error or warning: the one ``{code, message, row, column}`` shape.

    Ingestion's problems, every item of an API error answer (``backend.errors``)
    and a session's stored warnings (``backend.schemas.SessionOut``) are this.
    ``row`` is the 1-based line number in the uploaded file; ``column`` the
    header name as written in the file (or the canonical field name for
    headerless raw logs, or the request field an API error is about).
    """

    code: str
    message: str
    row: int | None = None
    column: str | None = None

    def as_dict(self) -> dict[str, object]:
        d: dict[str, object] = {"code": self.code, "message": self.message}
        if self.row is not None:
            d["row"] = self.row
        if self.column is not None:
            d["column"] = self.column
        return d


@dataclass(frozen=True)
class UploadMeta:
    """What the uploader says about a file besides its bytes."""

    task: str | None = None
    biceps_threshold: float | None = None
    triceps_threshold: float | None = None
    min_episode_s: float = 2.0
    #: damaged rows (wrong field count, unreadable cells): ``"strict"`` refuses the
    #: file naming each, ``"skip"`` leaves them out (at most 1% of the rows) with a warning
    on_bad_rows: str = "strict"

    @classmethod
    def given(cls, uploader: UploaderFields, *, min_episode_s: float) -> UploadMeta:
        """What an uploader gave (the API's form, the command line's arguments), with the
        shortest episode the settings keep."""
        return cls(
            task=uploader.task,
            biceps_threshold=uploader.biceps_threshold,
            triceps_threshold=uploader.triceps_threshold,
            min_episode_s=min_episode_s,
            on_bad_rows=uploader.on_bad_rows,
        )


class UploaderFields(Protocol):
    """The fields of an upload its uploader gives besides the file."""

    @property
    def task(self) -> str | None: ...
    @property
    def biceps_threshold(self) -> float | None: ...
    @property
    def triceps_threshold(self) -> float | None: ...
    @property
    def on_bad_rows(self) -> str: ...


@dataclass
class IngestResult:
    """A validated upload, ready to be stored in one transaction."""

    format: str  # "canonical" | "model-data" | "raw"
    sha256: str
    size: int
    episodes: list[Episode]
    warnings: list[Problem] = field(default_factory=list)
    #: the recording's digest (``backend.ingest.recording``); None: computed when stored
    content_sha256: str | None = None


class IngestError(Exception):
    """The upload is invalid; ``problems`` lists every problem found."""

    def __init__(self, problems: list[Problem], status: int = 422):
        self.problems = problems
        self.status = status
        super().__init__("; ".join(p.message for p in problems[:5]))
