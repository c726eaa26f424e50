"""A header file's data lines parsed while the file is still arriving.

The upload reader (``backend.api.upload``) feeds each piece of the file to a
:class:`BodyStream`. Once the header line is in, the stream decides whether the
file can take ingestion's fast path (``header._read_body``: a header on line 1,
comma or tab delimited, every column a known one); if so it hands each block of
complete lines, as soon as it has arrived, to a thread that parses it with the
same reader and options (``columns.read_float_block``; pandas lets go of the GIL
while it parses, so the event loop goes on receiving). Ingestion then takes the
parsed columns instead of parsing the bytes again, when everything it checks on
the whole file says the fast path applies and the stream's options are the ones
it would use (:meth:`BodyStream.columns`); otherwise it parses as it always did.
The stream is an accelerator only: it never decides what is accepted.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np

from backend.ingest.aliases import TEXT, map_header
from backend.ingest.detect import raw_delimiter, sniff_delimiter, split_header
from backend.ingest.text import BOM, MAX_COLUMNS

if TYPE_CHECKING:  # pandas is imported by the first upload, not when the web process starts
    from backend.ingest.columns import Columns

#: the key of a parse: (byte offset of the first data line, delimiter, columns, text columns)
StreamKey = tuple[int, str, int, frozenset[int]]

#: bytes of complete lines parsed at a time
BLOCK_BYTES = 2 << 20
#: a stream whose parser falls this far behind the arriving bytes gives up (ingestion
#: parses the file itself), so that queued blocks never hold much memory
MAX_QUEUED_BYTES = 32 << 20


def fast_key(
    body_start: int, delim: str, n_columns: int, text: set[int] | frozenset[int]
) -> StreamKey:
    """The :data:`StreamKey` of a fast-path parse (``header._read_body`` builds the same)."""
    return (body_start, delim, n_columns, frozenset(text))


def header_key(line: bytes) -> StreamKey | None:
    """The key of the fast path for a file whose first line is ``line`` (without its line
    break), or None when that file cannot take it or only ingestion can tell."""
    if line.startswith(BOM) or not line[:1].strip() or b"\x00" in line or b'"' in line:
        return None
    try:
        text = line.decode("utf-8").rstrip("\r")
    except UnicodeDecodeError:
        return None
    if raw_delimiter(text) is not None:
        return None
    delim = sniff_delimiter(text)
    if delim not in (",", "\t"):  # ";" may mean decimal commas: decided on the whole file
        return None
    names = split_header(text, delim)
    if len(names) > MAX_COLUMNS:
        return None
    hm = map_header(names)
    if len(hm.fields) != len(names):
        return None
    return fast_key(
        len(line) + 1, delim, len(names), {hm.fields[f] for f in TEXT if f in hm.fields}
    )


class BodyStream:
    """Feed it the file's pieces in order (:meth:`feed`), then :meth:`close` it at the end of
    the file; :meth:`columns` (blocking, from a worker thread) gives the parsed columns.
    ``block_bytes``: the size of the blocks parsed (tests use small ones).
    :meth:`cancel` when done with it, whatever happened: its thread ends."""

    def __init__(self, block_bytes: int = BLOCK_BYTES) -> None:
        self.block_bytes = block_bytes
        self.key: StreamKey | None = None
        self.taken = False  # ingestion took the parsed columns
        self._head: list[bytes] = []  # pieces until the header line is complete
        self._pending: list[bytes] = []  # pieces after the last parsed line break
        self._pending_size = 0
        self._futures: list[Future[Columns | None]] = []
        self._sizes: list[int] = []  # bytes of each submitted block
        self._parsed = 0  # blocks known to be parsed
        self._queued = 0  # bytes submitted and not known to be parsed
        self._pool: ThreadPoolExecutor | None = None
        self._off = False  # not the fast path, or given up

    def feed(self, piece: bytes) -> None:
        if self._off or not piece:
            return
        if self.key is None:
            self._head.append(piece)
            if b"\n" not in piece:
                return
            head = b"".join(self._head)
            self._head = []
            cut = head.index(b"\n")
            self.key = header_key(head[:cut])
            if self.key is None:
                self._off = True
                return
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="upload-parse")
            piece = head[cut + 1 :]
            if not piece:
                return
        self._pending.append(piece)
        self._pending_size += len(piece)
        if self._pending_size >= self.block_bytes:
            self._submit(final=False)

    def close(self) -> None:
        """The file is complete: parse what is left."""
        if not self._off and self.key is not None and self._pending_size:
            self._submit(final=True)

    def _submit(self, *, final: bool) -> None:
        block = b"".join(self._pending)
        cut = len(block) if final else block.rfind(b"\n") + 1
        rest = block[cut:]
        self._pending, self._pending_size = ([rest], len(rest)) if rest else ([], 0)
        if not cut:
            return
        self._done_queued()
        if self._queued + cut > MAX_QUEUED_BYTES:
            self.cancel()
            return
        self._queued += cut
        assert self._pool is not None and self.key is not None
        from backend.ingest.columns import read_float_block

        _, delim, n, text = self.key
        part = block[:cut] if cut < len(block) else block
        self._futures.append(self._pool.submit(read_float_block, part, list(range(n)), text, delim))
        self._sizes.append(cut)

    def _done_queued(self) -> None:
        while self._parsed < len(self._futures) and self._futures[self._parsed].done():
            self._queued -= self._sizes[self._parsed]
            self._parsed += 1

    def cancel(self) -> None:
        """Stop: queued blocks are dropped, the thread ends (after the block it is parsing,
        at most ``block_bytes``: waited for, so that no thread outlives the upload)."""
        self._off = True
        self._pending, self._head = [], []
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._futures, self._sizes, self._queued, self._parsed = [], [], 0, 0

    def columns(self, key: StreamKey, rows: int) -> Columns | None:
        """The parsed columns when the stream parsed the file with ``key`` and found
        ``rows`` data lines in it, else None (the caller parses the bytes)."""
        if self._off or key != self.key or not self._futures:
            return None
        try:
            parts = [f.result() for f in self._futures]
        except Exception:  # noqa: BLE001 - whatever failed, ingestion parses the bytes itself
            parts = [None]
        self.cancel()  # the thread ends; the results are kept below
        if any(p is None for p in parts):
            return None
        blocks = [p for p in parts if p is not None]
        del parts
        if sum(len(b[0]) for b in blocks) != rows:
            return None
        # filled a block at a time, each block freed once copied: the columns are not
        # held twice (np.empty's pages become resident only as they are written)
        out: Columns = {c: np.empty(rows, dtype=a.dtype) for c, a in blocks[0].items()}
        pos = 0
        for i in range(len(blocks)):
            block, blocks[i] = blocks[i], {}
            k = len(block[0])
            for c, a in block.items():
                out[c][pos : pos + k] = a
            pos += k
            del block
        self.taken = True
        return out
