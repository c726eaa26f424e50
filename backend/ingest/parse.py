"""``ingest(data, meta)``: uploaded bytes -> validated, segmented episodes.

Pure: no database, no files, no global state. Raises :class:`IngestError`
(status 422) listing every problem found, capped per code and column (see
``problems.CAP``). See ``detect`` for the detection rule.
"""

from __future__ import annotations

import hashlib
import math

from backend.ingest.columns import Table
from backend.ingest.detect import first_line, raw_delimiter, raw_delimiter_of
from backend.ingest.header import read_header_table
from backend.ingest.problems import Problems
from backend.ingest.raw import read_raw
from backend.ingest.recording import recording_sha256
from backend.ingest.segment import build_episodes, check_ranges, segment
from backend.ingest.text import LineBounds, prepare, to_utf8
from backend.ingest.types import IngestResult, UploadMeta
from backend.labels import task_problem


def _check_meta(meta: UploadMeta, problems: Problems) -> None:
    if meta.task and meta.task.strip() and (why := task_problem(meta.task.strip())):
        problems.add(
            "invalid_task", f"The upload's task {meta.task!r} is refused: {why}.", None, "task"
        )
    for f in ("biceps_threshold", "triceps_threshold"):
        v = getattr(meta, f)
        if v is None:
            continue
        try:
            x = float(v)
        except (TypeError, ValueError):
            problems.add("not_numeric", f"The upload's {f} {v!r} is not a number.", None, f)
            continue
        if not math.isfinite(x):
            problems.add("not_finite", f"The upload's {f} {v!r} is not a finite number.", None, f)
        elif not 0.0 <= x <= 100.0:
            problems.add("out_of_range", f"The upload's {f} {x:g} is outside 0-100.", None, f)


def _check_task_labels(table: Table, problems: Problems) -> None:
    """Task labels from the file's task column follow the rule of ``backend.labels``."""
    if table.task_codes is None:
        return
    column = table.colnames.get("task", "task")
    for i, label in enumerate(table.task_labels):
        why = task_problem(label) if label else None
        if why:
            rows = table.rows[table.task_codes == i]
            row = int(rows[0]) if rows.shape[0] else None
            where = f"Row {row}, {column}" if row else column
            problems.add(
                "invalid_task", f"{where}: the task {label!r} is refused: {why}.", row, column
            )


#: with ``on_bad_rows="skip"``, at most this share of a file's data rows may be damaged
BAD_ROWS_CEILING = 0.01


def _bad_rows(
    table: Table, bad: Problems, meta: UploadMeta, problems: Problems, warnings: Problems
) -> Table:
    """Damaged rows: errors by default; with ``on_bad_rows="skip"`` dropped and listed in
    the warnings, unless more than 1% of the data rows are damaged."""
    if not bad:
        return table
    if meta.on_bad_rows != "skip":
        problems.extend(bad)
        return table
    rows = bad.rows()
    n, total = int(rows.shape[0]), max(table.data_rows, 1)
    if n > BAD_ROWS_CEILING * total:
        problems.extend(bad)
        problems.add(
            "too_many_bad_rows",
            f"{n} of {total} data rows ({100.0 * n / total:.1f}%) are damaged, more than the "
            f"{100 * BAD_ROWS_CEILING:g}% that on_bad_rows=skip may leave out: the file is refused.",
        )
        return table
    warnings.extend(bad)
    shown = ", ".join(map(str, rows[:20].tolist())) + (", ..." if n > 20 else "")
    warnings.add(
        "bad_rows_skipped",
        f"{n} damaged rows of {total} were left out (on_bad_rows=skip): rows {shown}.",
        int(rows[0]),
    )
    return table.drop(rows)


def ingest(data: bytes, meta: UploadMeta, *, sha256: str | None = None) -> IngestResult:
    """Parse, validate and segment ``data``; ``sha256`` is its digest when the caller has it.
    The result carries the recording's digest too (``recording.recording_sha256``)."""
    problems = Problems()
    warnings = Problems()
    _check_meta(meta, problems)
    problems.raise_if_any()

    if not isinstance(data, bytes):
        data = bytes(data)
    text = to_utf8(data)  # UTF-16 decoded first: the bound is on the text ingestion reads
    LineBounds().feed(text)  # before any parsing: no runaway line or field
    buf = prepare(text)
    first, line = first_line(buf)
    bad = Problems()  # damaged rows: refused, or skipped on request (on_bad_rows)
    if raw_delimiter(line) is not None:
        table = read_raw(buf, raw_delimiter_of(buf, line), meta, problems, bad, warnings)
    else:
        table = read_header_table(buf, first, line, meta, problems, bad, warnings)
    table = _bad_rows(table, bad, meta, problems, warnings)

    _check_task_labels(table, problems)
    if table.task_codes is None and not (meta.task and meta.task.strip()):
        problems.add(
            "missing_task",
            "The file has no task column and the upload names no task: give the task "
            "(e.g. vertical or horizontal).",
            None,
            "task",
        )
    check_ranges(table, problems)
    problems.raise_if_any()
    starts, ends = segment(table, problems)
    problems.raise_if_any()
    episodes = build_episodes(table, starts, ends, meta, warnings)
    return IngestResult(
        format=table.format,
        sha256=sha256 or hashlib.sha256(data).hexdigest(),
        size=len(data),
        episodes=episodes,
        warnings=warnings.finish(),
        content_sha256=recording_sha256(episodes),
    )
