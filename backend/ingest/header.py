"""The two header formats (canonical, model-data): one vectorised path, pandas' C engine
on the mapped columns only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from backend.ingest.aliases import ALIASES, REQUIRED, TEXT, HeaderMap, map_header
from backend.ingest.columns import (
    NONFINITE_WORDS,
    Columns,
    Table,
    align,
    frame_columns,
    implicit_index,
    line_numbers,
    read_csv,
    read_float_columns,
    to_float,
    to_label_codes,
)
from backend.ingest.detect import is_number, sniff_delimiter, split_header
from backend.ingest.problems import Problems, fail, warn_truncated
from backend.ingest.text import MAX_COLUMNS, Lines, line_table
from backend.ingest.types import UploadMeta
from models.episode import CHANNEL_LABELS, CHANNELS

#: unknown columns warned about one by one; past this many, one warning names them all
MAX_UNMAPPED_LISTED = 3
#: names the one warning spells out (a header may have up to ``MAX_COLUMNS``)
MAX_UNMAPPED_NAMED = 20


def _text_codes(values: np.ndarray, strip: str = " \t") -> tuple[np.ndarray, list[str]]:
    """factorize a text column (empty -> ''), labels stripped."""
    codes, uniques = pd.factorize(pd.Series(values, dtype=object), use_na_sentinel=True)
    labels = [str(u).strip(strip) for u in uniques]
    # merge labels equal after stripping
    uniq: dict[str, int] = {}
    remap = np.empty(len(labels) + 1, dtype=np.int64)
    for i, lab in enumerate(labels):
        remap[i] = uniq.setdefault(lab, len(uniq))
    remap[-1] = uniq.setdefault("", len(uniq))  # code -1 (empty cell)
    out_labels = list(uniq)
    return remap[codes], out_labels


def _line_start(buf: bytes, k: int) -> int:
    """Byte offset where 0-based line ``k`` starts (len(buf) when past the end)."""
    pos = 0
    for _ in range(k):
        nxt = buf.find(b"\n", pos)
        if nxt < 0:
            return len(buf)
        pos = nxt + 1
    return pos


#: bytes that are no value: what the lines after a file's last value may hold (with the
#: delimiter), see :func:`data_end`
_NO_VALUE = b" \t\r\n\x00"
#: bytes of the file's end looked at a time by :func:`data_end`
_TAIL_BYTES = 1 << 16


def data_end(buf: bytes, start: int, delim: str) -> int:
    """Byte offset just past the line holding the last value after ``start``; ``start``
    when there is none.

    The lines after it hold no value: empty lines (LF or CRLF), whitespace, and lines of
    only delimiters (a spreadsheet's empty rows, ``,,,,,``). They are no rows, however
    many: not parsed, not counted, no truncated row nor field count error (ADR 0018).
    A short last row that holds a value is still one (``_drop_truncated_last_row``).
    Looks at the end a block at a time: no copy of the file.
    """
    chars = _NO_VALUE if delim == " " else _NO_VALUE + delim.encode()
    end = len(buf)
    while end > start:
        lo = max(start, end - _TAIL_BYTES)
        kept = len(buf[lo:end].rstrip(chars))
        if kept:
            nl = buf.find(b"\n", lo + kept)
            return len(buf) if nl < 0 else nl + 1
        end = lo
    return start


def _read_body(
    buf: bytes,
    body_start: int,
    end: int,
    delim: str,
    hn: int,
    hm: HeaderMap,
    dtype: dict[int, type[str]],
) -> tuple[Columns, np.ndarray, np.ndarray, np.ndarray]:
    """Parse the data lines (bytes ``body_start`` to ``end``, :func:`data_end`); return the
    columns and per-row blank / wrong-field-count masks and field counts.

    Fast path (every column mapped, no quotes): every column is parsed straight to
    float64 (text columns as text, see ``read_float_columns``), or, when some cell is
    not a number, with pandas' type inference; pandas itself rejects rows with too
    many fields, and a single delimiter count over the bytes then proves no row has
    too few. Anything else takes the full path: a vectorised per-line field count,
    then pandas on the mapped columns only.
    """
    opts: dict[str, Any] = {"sep": r"\s+" if delim == " " else delim}
    if delim == ";" and buf.find(b",", body_start) >= 0:
        opts["decimal"] = ","  # European spreadsheets: 0,05;30;...
    if len(hm.fields) == hn and delim != " " and buf.find(b'"', body_start) < 0:
        # bytes.count: no temporary array the size of the file
        n_lines = buf.count(b"\n", body_start, end) + (1 if buf[end - 1 : end] != b"\n" else 0)
        if body_start and buf.count(b"\n", 0, body_start) == 1:
            src, header = buf, 0  # header on line 1: the parser skips it, no copy of the body
        else:
            src, header = buf[body_start:end], None
        names = list(range(hn))
        # nrows: the lines after the last value are not read (data_end)
        opts["nrows"] = n_lines
        cols = read_float_columns(src, n_lines, set(dtype), header, names=names, **opts)
        if cols is None:
            try:
                df = read_csv(
                    src, header=header, names=names, dtype=dtype, raise_parser=True, **opts
                )
                cols = None if implicit_index(df) else frame_columns(df)
                del df
            except pd.errors.ParserError:
                cols = None
        if (
            cols is not None
            and len(cols[0]) == n_lines
            and not pd.isna(cols[hm.fields["time_s"]]).any()
            and buf.count(delim.encode(), body_start, end) == (hn - 1) * n_lines
        ):
            z = np.zeros(n_lines, dtype=bool)
            # every row has hn fields: one value broadcast, not an array per row
            return cols, z, z.copy(), np.broadcast_to(np.int64(hn), (n_lines,))
        del cols
        del opts["nrows"]
    body = buf[body_start:end]
    lines = line_table(
        body,
        delim,
        quoted=False if delim == " " else None,
        line_offset=buf.count(b"\n", 0, body_start),
    )
    nf = lines.nfields
    blank = nf == 0
    wrong = ~blank & (nf != hn)
    if wrong.any():
        cand = np.flatnonzero(wrong)
        ws = _blank_lines(body, lines, cand)
        blank[cand[ws]] = True
        wrong[cand[ws]] = False
    maxf = int(max(hn, int(nf.max()) if nf.shape[0] else hn))
    df = read_csv(
        body,
        names=list(range(maxf)),
        usecols=sorted(hm.fields.values()),
        dtype=dtype,
        **opts,
    )
    n = align(df, lines, 0)
    return frame_columns(df), blank[:n], wrong[:n], nf[:n]


def _blank_lines(buf: bytes, lines: Lines, idx: np.ndarray) -> np.ndarray:
    """Which of the given lines are whitespace-only."""
    return np.array([not lines.text(buf, int(i)).strip(" \t\r\x00") for i in idx], dtype=bool)


def read_header_table(
    buf: bytes,
    first: int,
    header: str,
    meta: UploadMeta,
    problems: Problems,
    bad: Problems,
    warnings: Problems,
) -> Table:
    """The elbow rows of a canonical or model-data file. Damaged rows (wrong field
    count, unreadable cells) are reported in ``bad`` (skippable, see ``parse``),
    everything else in ``problems``."""
    delim = sniff_delimiter(header)
    names = split_header(header, delim)
    if len(names) > MAX_COLUMNS:
        raise fail(
            "too_many_columns",
            f"The header row names {len(names)} columns, more than the {MAX_COLUMNS} a session "
            "file may have.",
            row=first + 1,
        )
    if names and all(is_number(n) for n in names):
        raise fail(
            "missing_header",
            f"Line {first + 1} holds {len(names)} numbers but no column names: add a header row "
            "naming the columns (e.g. time_s,angle_deg,biceps_effort,triceps_effort,"
            "biceps_threshold,triceps_threshold).",
            row=first + 1,
        )
    hm = map_header(names)
    fmt = "model-data" if "device_type" in hm.fields else "canonical"
    hdr_row = first + 1
    for what, i, j in hm.duplicates:
        a, b = names[i], names[j]
        if a.lower() == b.lower():
            msg = f"The column {b!r} appears twice in the header (columns {i + 1} and {j + 1})."
        else:
            msg = (
                f"The columns {a!r} and {b!r} both give the {what} (columns {i + 1} and {j + 1}); "
                "keep only one of them."
            )
        problems.add("duplicate_column", msg, hdr_row, b)
    for f in REQUIRED:
        if f not in hm.fields:
            accepted = ", ".join(ALIASES[f])
            problems.add(
                "missing_column",
                f"The file has no {f} column (accepted names: {accepted}).",
                hdr_row,
                f,
            )
    problems.raise_if_any()

    if len(hm.unmapped) <= MAX_UNMAPPED_LISTED:
        for i in hm.unmapped:
            warnings.add(
                "unmapped_column",
                f"The column {names[i]!r} is not used (not a known column name).",
                None,
                names[i],
            )
    else:  # e.g. a model-data log's IMU columns: one warning, not one a column
        unused = [repr(names[i]) for i in hm.unmapped]
        listed = ", ".join(unused[:MAX_UNMAPPED_NAMED])
        if len(unused) > MAX_UNMAPPED_NAMED:
            listed += f" and {len(unused) - MAX_UNMAPPED_NAMED} more"
        warnings.add(
            "unmapped_columns",
            f"{len(unused)} columns are not used (not known column names): {listed}.",
        )
    if hm.hand:
        warnings.add(
            "hand_columns_ignored",
            f"{len(hm.hand)} hand-controller columns (e.g. {names[hm.hand[0]]!r}) are ignored; "
            "only the elbow is analysed.",
        )

    hn = len(names)
    body_start = _line_start(buf, first + 1)
    end = data_end(buf, body_start, delim)
    if end == body_start:
        raise fail("header_only", "The file has a header row but no data rows.", row=hdr_row)
    dtype = {hm.fields[f]: str for f in TEXT if f in hm.fields}
    df, blank, wrong, nf = _read_body(buf, body_start, end, delim, hn, hm, dtype)
    n = blank.shape[0]
    if blank.all():
        raise fail("header_only", "The file has a header row but no data rows.", row=hdr_row)
    line_no = line_numbers(first + 2, n)  # 1-based file lines
    _skip_marker_row(df[hm.fields["time_s"]], blank, wrong, line_no, hm, warnings)
    _drop_truncated_last_row(blank, wrong, nf, hn, line_no, warnings)
    if blank.all():
        raise fail("header_only", "The file has a header row but no data rows.", row=hdr_row)
    bad.add_where(
        "field_count",
        wrong,
        line_no,
        None,
        lambda v, r: f"Row {r} has {v} values but the header has {hn} columns.",
        nf,
    )
    keep = ~(blank | wrong)

    if "device_type" in hm.fields:
        dev_codes, dev_labels = _text_codes(df[hm.fields["device_type"]], " \t\x00")
        elbow = np.array([lab.upper() == "E" for lab in dev_labels], dtype=bool)
        sel = keep & elbow[dev_codes]
        if keep.any() and not sel.any():
            raise fail(
                "no_elbow_rows",
                f"The file has no elbow rows: no row has device_type E "
                f"(column {hm.column('device_type')!r}).",
                column=hm.column("device_type"),
            )
    else:
        sel = keep
    everything = bool(sel.all())
    rows = line_no if everything else line_no[sel]

    def col(f: str) -> np.ndarray:
        v = df[hm.fields[f]]
        return v if everything else v[sel]

    cols: dict[str, np.ndarray] = {}
    colnames = {f: hm.column(f) for f in hm.fields}
    for f in REQUIRED:
        cols[f] = to_float(col(f), rows, colnames[f], bad)
    for f, metav in (
        ("biceps_threshold", meta.biceps_threshold),
        ("triceps_threshold", meta.triceps_threshold),
    ):
        if f in hm.fields:
            v = to_float(col(f), rows, colnames[f], bad, empty_ok=metav is not None)
            if metav is not None:
                v = np.where(np.isnan(v), float(metav), v)  # invalid cells are already reported
            cols[f] = v
        elif metav is not None:
            cols[f] = np.full(rows.shape[0], float(metav))
            colnames[f] = f
    missing_th = [f for f in ("biceps_threshold", "triceps_threshold") if f not in cols]
    if missing_th:
        raise_missing_thresholds(problems, missing_th)
    for f in ("biceps_gain", "triceps_gain"):
        if f in hm.fields:
            cols[f] = to_float(col(f), rows, colnames[f], bad, empty_ok=True)
    channels: dict[str, np.ndarray] = {}
    for f in CHANNELS:
        if f not in hm.fields:
            continue
        if f in CHANNEL_LABELS:
            channels[f] = to_label_codes(col(f), rows, f, colnames[f], bad)
        else:
            channels[f] = to_float(col(f), rows, colnames[f], bad, empty_ok=True)

    t = Table(fmt, rows, cols, colnames, channels=channels, data_rows=int(np.count_nonzero(~blank)))
    if "task" in hm.fields:
        codes, labels = _text_codes(col("task"))
        if "" in labels:
            e = labels.index("")
            fill = (meta.task or "").strip()
            if fill and fill in labels:
                codes = np.where(codes == e, labels.index(fill), codes)
            elif fill:
                labels[e] = fill
            else:
                problems.add_rows(
                    "missing_task",
                    rows[codes == e],
                    colnames["task"],
                    lambda k, r: (
                        f"Row {r}, {colnames['task']}: the task is empty and the upload names no task."
                    ),
                )
        t.task_codes, t.task_labels = codes, labels
    if "episode" in hm.fields:
        t.episode_codes, _ = _text_codes(col("episode"))
    return t


def _first_data_row(blank: np.ndarray) -> int:
    return int(np.argmax(~blank))


def _skip_marker_row(
    time_col: np.ndarray,
    blank: np.ndarray,
    wrong: np.ndarray,
    line_no: np.ndarray,
    hm: HeaderMap,
    warnings: Problems,
) -> None:
    """A word in the time cell of the first data row (``START``) marks the start of the
    recording: that row is skipped, with a warning."""
    if time_col.dtype.kind != "O":
        return
    i = _first_data_row(blank)
    v = time_col[i]
    if not isinstance(v, str):
        return
    word = v.strip().strip('"')
    if not (word.isalpha() and word.lower() not in NONFINITE_WORDS):
        return
    blank[i] = True
    wrong[i] = False
    r = int(line_no[i])
    warnings.add(
        "marker_row",
        f"Row {r} is a marker row ({hm.column('time_s')} is {word[:24]!r}), not a sample: skipped.",
        r,
        hm.column("time_s"),
    )


def _drop_truncated_last_row(
    blank: np.ndarray,
    wrong: np.ndarray,
    nf: np.ndarray,
    hn: int,
    line_no: np.ndarray,
    warnings: Problems,
) -> None:
    """A short last data row is a recording stopped mid-write: dropped, with a warning."""
    # the last data row, and whether one comes before it, without an index array of the
    # file's rows (an upload's memory peak: docs/benchmarks.md)
    n = blank.shape[0]
    if n == 0:
        return
    i = n - 1 - int(np.argmin(blank[::-1]))
    if blank[i] or blank[:i].all():
        return
    if not (wrong[i] and nf[i] < hn):
        return
    blank[i] = True
    wrong[i] = False
    warn_truncated(warnings, int(line_no[i]), int(nf[i]), hn)


def raise_missing_thresholds(problems: Problems, missing: list[str]) -> None:
    which = " and ".join(missing)
    problems.add(
        "missing_thresholds",
        f"The file has no {which} column and the upload gives none: give the biceps and "
        "triceps threshold pair with the upload (biceps_threshold and triceps_threshold).",
        None,
        missing[0],
    )
