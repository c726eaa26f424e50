"""Reading a multipart upload as it streams in: no spooling to disk, bounded early.

The upload route declares no body parameters, so FastAPI runs the guard
(credentials, scope) and the path lookups *before* a byte of the body is read;
only then :func:`read_multipart` pulls the body, keeps the small form fields and
collects the file's bytes. While they arrive, every line is checked against the
ingestion bound (``backend.ingest.text.StreamBounds``): a runaway header or field
is a 422 naming its row as soon as it is seen, not after the whole body. The file's
SHA-256 is computed on the way too.
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from fastapi import Request
from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header

from backend.errors import ApiError
from backend.ingest.text import StreamBounds

#: a form field (task, notes, ...) is never longer than this
MAX_FIELD_BYTES = 64 * 1024
MAX_PARTS = 32


@dataclass
class Upload:
    """The file part (name, bytes, SHA-256 hex digest) and the text fields of one multipart
    body."""

    filename: str | None = None
    content: bytes | None = field(default=None, repr=False)  # never a file in a log line
    sha256: str | None = None
    fields: dict[str, str] = field(default_factory=dict)


class _Digest:
    """The file's SHA-256, computed as the pieces arrive in a thread of its own (hashlib
    lets go of the GIL), so that reading the body does not wait for it."""

    def __init__(self) -> None:
        self._hash = hashlib.sha256()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="upload-sha256")

    def update(self, piece: bytes) -> None:
        self._pool.submit(self._hash.update, piece)  # one thread: in order

    def hexdigest(self) -> str:
        self._pool.shutdown(wait=True)
        return self._hash.hexdigest()

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class _Reader:
    def __init__(self, limit: int, file_field: str) -> None:
        self.limit = limit
        self.file_field = file_field
        self.upload = Upload()
        self.parts = 0
        self._hname = b""
        self._hvalue = b""
        self._disposition = b""
        self._name: str | None = None
        self._is_file = False
        self._chunks: list[bytes] = []
        self._digest = _Digest()  # hashed as it arrives: no pass over the file later
        self._size = 0
        self._bounds = StreamBounds()
        self._field = bytearray()

    def on_part_begin(self) -> None:
        self.parts += 1
        if self.parts > MAX_PARTS:
            raise ApiError(422, "invalid", f"the form has more than {MAX_PARTS} parts")
        self._disposition, self._name, self._is_file = b"", None, False
        self._field = bytearray()

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._hname += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._hvalue += data[start:end]
        if len(self._hvalue) > MAX_FIELD_BYTES:
            raise ApiError(422, "invalid", "a form part's header is too long")

    def on_header_end(self) -> None:
        if self._hname.lower() == b"content-disposition":
            self._disposition = self._hvalue
        self._hname, self._hvalue = b"", b""

    def on_headers_finished(self) -> None:
        _, options = parse_options_header(self._disposition)
        name = options.get(b"name")
        if name is None:
            raise ApiError(422, "invalid", "a form part has no name")
        self._name = name.decode("utf-8", "replace")
        self._is_file = self._name == self.file_field
        if self._is_file:
            if self.upload.content is not None or self._chunks:
                raise ApiError(422, "invalid", "the form has more than one file", column="file")
            fn = options.get(b"filename")
            self.upload.filename = fn.decode("utf-8", "replace") if fn is not None else None

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        if self._is_file:
            piece = data[start:end]
            self._size += len(piece)
            if self._size > self.limit:
                raise ApiError(
                    413,
                    "too_large",
                    f"the file is larger than the limit of {self.limit // (1024 * 1024)} MB",
                    column="file",
                )
            self._bounds.feed(piece)  # IngestError (422) naming the row of a runaway line
            self._digest.update(piece)
            self._chunks.append(piece)
        else:
            self._field += data[start:end]
            if len(self._field) > MAX_FIELD_BYTES:
                raise ApiError(
                    422, "invalid", f"{self._name}: the value is too long", column=self._name
                )

    def close(self) -> None:
        self._digest.close()

    def on_part_end(self) -> None:
        if self._is_file:
            self.upload.content = b"".join(self._chunks)
            self.upload.sha256 = self._digest.hexdigest()
            self._chunks = []
        elif self._name is not None:
            self.upload.fields[self._name] = self._field.decode("utf-8", "replace")


async def read_multipart(request: Request, *, limit: int, file_field: str = "file") -> Upload:
    """The body of a ``multipart/form-data`` request, read once, as it arrives.

    413 when the file exceeds ``limit`` bytes, 422 (``IngestError``) at the first
    line over the ingestion bound, 422 when the body is not a multipart form.
    """
    ctype, params = parse_options_header(request.headers.get("content-type", ""))
    boundary = params.get(b"boundary")
    if ctype != b"multipart/form-data" or not boundary:
        raise ApiError(
            422, "invalid", "the upload must be a multipart/form-data form with a file part"
        )
    r = _Reader(limit, file_field)
    parser = MultipartParser(
        boundary,
        {
            "on_part_begin": r.on_part_begin,
            "on_part_data": r.on_part_data,
            "on_part_end": r.on_part_end,
            "on_header_field": r.on_header_field,
            "on_header_value": r.on_header_value,
            "on_header_end": r.on_header_end,
            "on_headers_finished": r.on_headers_finished,
        },
    )
    try:
        async for chunk in request.stream():
            parser.write(chunk)
        parser.finalize()
    except MultipartParseError:
        raise ApiError(422, "invalid", "the upload is not a well-formed multipart form") from None
    finally:
        r.close()
    if r.parts == 0:
        raise ApiError(422, "invalid", "the upload is not a well-formed multipart form")
    return r.upload
