"""Bytes to checked text: BOM, NUL-prefixed raw rows, UTF-8, line table."""

from __future__ import annotations

import codecs
import csv
import io
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from backend.ingest.problems import fail
from backend.ingest.types import IngestError

BOM = b"\xef\xbb\xbf"
#: the byte-order marks of UTF-16 text (Excel's "Unicode Text" export: little-endian, tabs)
UTF16_BOMS = {b"\xff\xfe": "utf-16-le", b"\xfe\xff": "utf-16-be"}
#: Bounds checked before any parsing: no line (the header included) may be longer,
#: no header may name more columns. A session row is ~60 bytes; these leave room
#: for wide research logs and refuse a runaway line or field at once.
MAX_LINE_BYTES = 64 * 1024
MAX_COLUMNS = 1000
_SLICE = 1 << 20

_LEADING_NUL = re.compile(rb"(?m)^[ \t\x00]*\x00")
_NON_SPACE = re.compile(rb"\S")


def _line_of(buf: bytes, pos: int) -> int:
    return buf.count(b"\n", 0, pos) + 1


def utf16_encoding(start: bytes) -> str | None:
    """The UTF-16 codec named by a file's first two bytes (its byte-order mark), else None."""
    return UTF16_BOMS.get(bytes(start[:2]))


def to_utf8(data: bytes) -> bytes:
    """A UTF-16 file (by its byte-order mark) as UTF-8; any other file as it is.

    An odd last byte (a recording stopped mid-write) is left out: the row it ends is then
    a short last row like any other. ``not_text`` names the line that does not decode.
    """
    encoding = utf16_encoding(data)
    if encoding is None:
        return data
    body = memoryview(data)[2 : len(data) - (len(data) % 2)]
    try:
        return bytes(body).decode(encoding).encode("utf-8")
    except UnicodeDecodeError as e:
        row = bytes(body[: e.start]).decode(encoding, "replace").count("\n") + 1
        raise fail(
            "not_text",
            f"The file starts as UTF-16 text but line {row} is not valid UTF-16. "
            "Save or export the file as UTF-8 CSV.",
            row=row,
        ) from None


def _bare_crs(buf: bytes, end: int) -> int:
    """How many carriage returns of ``buf[:end]``, part of one line, another byte of the
    line follows: the line breaks of a file whose lines end in CR only."""
    return buf.count(b"\r", 0, end - 1)


#: bare carriage returns in a first line that ends in LF that make it a CR-only file's
#: rows (one may be a stray CR in a header cell: that file is read, and refused as it is)
CR_ONLY_BREAKS = 2


def _cr_only() -> IngestError:
    return fail(
        "cr_line_endings",
        "The file's lines end in a carriage return only (an old Mac format), so it reads as "
        "one line. Save or export it as CSV UTF-8 and upload that.",
    )


def prepare(data: bytes) -> bytes:
    """Return the text (UTF-8, ``to_utf8``) as bytes: BOM and line-leading NUL bytes removed.

    Raises ``empty_file``, ``not_text`` or ``cr_line_endings``. Line numbers are unchanged.
    """
    buf = data[3:] if data.startswith(BOM) else data
    if b"\x00" in buf:
        # common case first (one NUL opening a line: fast C replace), then the rest
        buf = buf.replace(b"\n\x00", b"\n")
        if buf.startswith(b"\x00"):
            buf = buf[1:]
        if b"\x00" in buf:
            buf = _LEADING_NUL.sub(b"", buf)
    if _NON_SPACE.search(buf) is None:
        raise fail("empty_file", "The file is empty: it contains no data.")
    lf = buf.find(b"\n")
    if lf < 0:  # one line: any CR inside it but a last one is a break
        if _bare_crs(buf, len(buf.rstrip()) + 1):
            raise _cr_only()
    elif _bare_crs(buf, lf) >= CR_ONLY_BREAKS:
        raise _cr_only()
    # a NUL byte anywhere but at a line start means binary content
    pos = buf.find(b"\x00")
    if pos >= 0:
        row = _line_of(buf, pos)
        raise fail(
            "not_text",
            f"The file is not a text (CSV) file: it contains binary content (first at line {row}).",
            row=row,
        )
    if not buf.isascii():
        try:
            buf.decode("utf-8")
        except UnicodeDecodeError as e:
            row = _line_of(buf, e.start)
            raise fail(
                "not_text",
                f"The file is not UTF-8 text: line {row} contains bytes that are not valid UTF-8. "
                "Save or export the file as UTF-8 CSV.",
                row=row,
            ) from None
    return buf


class LineBounds:
    """Checks, chunk by chunk as bytes arrive, that no line exceeds ``MAX_LINE_BYTES``.

    ``feed`` raises :class:`IngestError` (``line_too_long``, naming the row) as soon
    as one does, so an upload stops before the rest of it is read.
    """

    def __init__(self, limit: int = MAX_LINE_BYTES) -> None:
        self.limit = limit
        self.lines = 0  # complete lines seen
        self.current = 0  # bytes of the line in progress
        self._bare_crs = 0  # CRs in the first line that no LF follows
        self._cr_last = False  # the last piece of the first line ended in a CR

    def feed(self, chunk: bytes | bytearray | memoryview) -> None:
        if not self.lines and chunk:
            self._watch_first_line(chunk if isinstance(chunk, bytes) else bytes(chunk))
        if isinstance(chunk, bytes) and len(chunk) <= self.limit:
            self._feed_short(chunk)
            return
        view = memoryview(chunk).cast("B")
        for off in range(0, len(view), _SLICE):  # bounded scratch memory
            self._feed(np.frombuffer(view[off : off + _SLICE], dtype=np.uint8))

    def _feed_short(self, chunk: bytes) -> None:
        """A chunk no longer than the bound (a network read): no line inside it can be
        over the bound, only the one it continues and the one it leaves open."""
        first = chunk.find(b"\n")
        if first < 0:
            self.current += len(chunk)
        else:
            if self.current + first > self.limit:
                self._fail(self.lines + 1)
            self.lines += chunk.count(b"\n")
            self.current = len(chunk) - chunk.rfind(b"\n") - 1
        if self.current > self.limit:
            self._fail(self.lines + 1)

    def _feed(self, a: np.ndarray) -> None:
        nl = np.flatnonzero(a == 10)
        if nl.shape[0] == 0:
            self.current += a.shape[0]
        else:
            if self.current + int(nl[0]) > self.limit:
                self._fail(self.lines + 1)
            if nl.shape[0] > 1:
                gaps = np.diff(nl) - 1
                k = int(np.argmax(gaps))
                if int(gaps[k]) > self.limit:
                    self._fail(self.lines + 2 + k)
            self.lines += int(nl.shape[0])
            self.current = a.shape[0] - int(nl[-1]) - 1
        if self.current > self.limit:
            self._fail(self.lines + 1)

    def _watch_first_line(self, chunk: bytes) -> None:
        """Note whether the first line, arriving in pieces, breaks at a bare CR (a CRLF split
        between two pieces is no such break)."""
        end = chunk.find(b"\n")
        end = len(chunk) if end < 0 else end
        self._bare_crs += int(self._cr_last and end > 0) + _bare_crs(chunk, end)
        self._cr_last = end == len(chunk) and chunk.endswith(b"\r")

    @property
    def cr_in_first(self) -> bool:
        """Whether the first line reads as the rows of a file whose lines end in CR only."""
        return self._bare_crs >= CR_ONLY_BREAKS

    def _fail(self, row: int) -> None:
        if row == 1 and self.cr_in_first:
            raise _cr_only()
        what = "The header row" if row == 1 else f"Row {row}"
        raise fail(
            "line_too_long",
            f"{what} is longer than {self.limit // 1024} KiB, more than any session file's "
            "row: a value in it is far too long (or the file is not a session log).",
            row=row,
        )


class StreamBounds:
    """``LineBounds`` over an upload as it arrives; a UTF-16 file (by its byte-order mark) is
    decoded piece by piece first, so that its lines are bounded as ``ingest`` will see them."""

    def __init__(self) -> None:
        self.bounds = LineBounds()
        self._start = b""  # the first bytes, until the mark can be told
        self._decoder: codecs.IncrementalDecoder | None = None
        self._decided = False

    def feed(self, piece: bytes) -> None:
        if not self._decided:
            self._start += piece
            if len(self._start) < 2:
                return
            piece, self._start, self._decided = self._start, b"", True
            encoding = utf16_encoding(piece)
            if encoding is not None:
                self._decoder = codecs.getincrementaldecoder(encoding)(errors="replace")
                piece = piece[2:]
        if self._decoder is not None:
            piece = self._decoder.decode(piece).encode("utf-8")
        self.bounds.feed(piece)


@dataclass
class Lines:
    """Where each line of ``buf`` starts and ends, and how many fields it has."""

    starts: np.ndarray  # int64 byte offsets
    ends: np.ndarray  # int64, exclusive, without the line break (and \r)
    nfields: np.ndarray  # int64; 0 for an empty line

    @property
    def count(self) -> int:
        return int(self.starts.shape[0])

    def text(self, buf: bytes, i: int) -> str:
        return buf[int(self.starts[i]) : int(self.ends[i])].decode("utf-8", "replace")


def line_table(buf: bytes, delim: str, quoted: bool | None = None, line_offset: int = 0) -> Lines:
    """Vectorised line scan: offsets and field counts (delimiters + 1).

    ``delim=" "`` means whitespace-delimited (runs of spaces or tabs). With double quotes in the file the count is done by the csv module (a
    slower Python path: quoted fields may contain the delimiter). ``line_offset``:
    file lines before ``buf``, for messages.
    """
    a = np.frombuffer(buf, dtype=np.uint8)
    n = a.shape[0]
    nl = np.flatnonzero(a == 10)
    starts = np.concatenate(([0], nl + 1)).astype(np.int64)
    if starts[-1] >= n:
        starts = starts[:-1]
    ends = np.concatenate((nl, [n]))[: starts.shape[0]].astype(np.int64)
    if n:
        cr = (ends > starts) & (a[np.maximum(ends - 1, 0)] == 13)
        ends = ends - cr
    empty = ends == starts
    if quoted is None:
        quoted = b'"' in buf
    if starts.shape[0] == 0:
        return Lines(starts, ends, np.zeros(0, np.int64))
    if delim == " ":
        # whitespace-delimited: a field is a run of non-blank bytes (runs of spaces
        # and tabs separate, leading and trailing blanks do not count)
        ws = (a == 32) | (a == 9) | (a == 13) | (a == 10)
        token = ~ws
        token[1:] &= ws[:-1]
        counts = np.add.reduceat(token, starts, dtype=np.int64)
    elif not quoted:
        d = ord(delim)
        counts = np.add.reduceat(a == d, starts, dtype=np.int64) + 1
    else:
        text = buf.decode("utf-8", "replace")
        reader = csv.reader(io.StringIO(text, newline=""), delimiter=delim)
        done = [0]  # physical lines read by the last complete record

        def lengths() -> Iterator[int]:
            for r in reader:
                done[0] = reader.line_num
                yield len(r)

        try:
            counts = np.fromiter(lengths(), dtype=np.int64)
        except csv.Error:
            # e.g. a quoted value spanning many lines, over the csv module's field limit
            row = done[0] + 1 + line_offset
            raise fail(
                "unreadable",
                f"Row {row}: a quoted value is too long or never closed (it runs over "
                "several lines). Remove the stray quote character.",
                row=row,
            ) from None
        if counts.shape[0] != starts.shape[0]:
            # quoted line breaks: fall back to a plain count per physical line
            counts = np.add.reduceat(a == ord(delim), starts, dtype=np.int64) + 1
    counts = np.where(empty, 0, counts)
    return Lines(starts, ends, counts)
