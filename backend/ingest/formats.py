"""Reading the three upload formats into one columnar :class:`Table`.

Detection (on the first non-blank line, after BOM and leading NUL bytes):

* no header -- every field is a number (a Dual Mode parameter line), the line
  is two whitespace-separated numbers (a gains line), or the first field is a
  one-letter device type followed by a number (a data row): **raw** stream log;
* otherwise a header row: **model-data** when one of its (non-hand) columns is
  ``device_type``, else **canonical**.

Both header formats are read by the same vectorised path (pandas C engine on
the mapped columns only); raw logs are read by one pandas pass over every line
with the lines classified by their first field.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from backend.ingest.aliases import ALIASES, REQUIRED, TEXT, HeaderMap, map_header
from backend.ingest.problems import Problems, fail
from backend.ingest.text import Lines, line_table
from backend.ingest.types import UploadMeta

_NUM = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*$")
_NONFINITE_WORDS = {
    "nan",
    "-nan",
    "+nan",
    "inf",
    "-inf",
    "+inf",
    "infinity",
    "-infinity",
    "+infinity",
}
_NON_SPACE = re.compile(rb"\S")

# raw data rows: device_type,time,tricep_emg,bicep_emg,tricep_effort,bicep_effort,
# joint_position,battery_current,sync_bit[,extra...]
RAW_DATA_FIELDS = 9
RAW_PARAM_FIELDS = 15
RAW_COLS = {"time_s": 1, "triceps_effort": 4, "biceps_effort": 5, "angle_deg": 6}
RAW_PARAM_COLS = {"biceps_threshold": 3, "triceps_threshold": 4}


def is_number(s: str) -> bool:
    return bool(_NUM.match(s))


@dataclass
class Table:
    """Elbow rows of one file, as float64 columns, with their file line numbers."""

    format: str
    rows: np.ndarray  # int64, 1-based file line of each row
    cols: dict[str, np.ndarray]  # canonical numeric field -> float64 (NaN where invalid)
    colnames: dict[str, str]  # canonical field -> column name for messages
    task_codes: np.ndarray | None = None  # int64 index into task_labels, per row
    task_labels: list[str] = field(default_factory=list)
    episode_codes: np.ndarray | None = None  # int64 per row, when the file has an episode column


# ---------------------------------------------------------------- detection


def first_line(buf: bytes) -> tuple[int, str]:
    """0-based index and text of the first non-blank line."""
    m = _NON_SPACE.search(buf)
    assert m is not None  # prepare() rejected blank files
    start = buf.rfind(b"\n", 0, m.start()) + 1
    end = buf.find(b"\n", m.start())
    if end < 0:
        end = len(buf)
    return buf.count(b"\n", 0, start), buf[start:end].decode("utf-8").rstrip("\r")


def sniff_delimiter(line: str) -> str:
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else ","


def looks_raw(line: str) -> bool:
    fields = line.split(",")
    if all(is_number(f) for f in fields):
        # a parameter line; other all-number lines are a header-less table (see
        # read_header_table: missing_header)
        return len(fields) == RAW_PARAM_FIELDS
    if len(fields) == 1:
        parts = line.split()
        return len(parts) >= 2 and all(is_number(p) for p in parts)
    head = fields[0].strip(" \t\x00")
    return len(head) == 1 and head.isalpha() and is_number(fields[1])


def split_header(line: str, delim: str) -> list[str]:
    # A stray carriage return inside the line (not a CRLF ending) makes the csv module
    # raise on quoted headers; it is never part of a column name.
    line = line.replace("\r", " ")
    names = next(csv.reader([line], delimiter=delim), []) if '"' in line else line.split(delim)
    return [n.strip().strip('"').strip() for n in names]


# ---------------------------------------------------------------- helpers


def _show(v: object) -> str:
    s = str(v)
    return repr(s if len(s) <= 24 else s[:24] + "...")


def to_float(
    values: np.ndarray,
    rows: np.ndarray,
    column: str,
    problems: Problems,
    *,
    empty_ok: bool = False,
) -> np.ndarray:
    """float64 column; NaN where empty or invalid, each problem reported by row.

    Codes: ``missing_value`` (empty cell, unless ``empty_ok``), ``not_numeric``,
    ``not_finite`` (NaN, inf).
    """
    if values.dtype.kind in "iub":
        return values.astype(np.float64)
    if values.dtype.kind == "f":
        out = values.astype(np.float64, copy=False)
        if np.isfinite(out).all():
            return out
        empty = np.isnan(out)
        inf = np.isinf(out)
        if inf.any():
            problems.add_rows(
                "not_finite",
                rows[inf],
                column,
                lambda k, r: (
                    f"Row {r}, {column}: the value is infinite; a finite number is needed."
                ),
            )
            out = np.where(inf, np.nan, out)
    else:
        s = pd.Series(values, dtype=object)
        empty = s.isna().to_numpy()
        num = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
        failed = np.isnan(num) & ~empty
        nonfinite = np.isinf(num)
        if failed.any():
            idx = np.flatnonzero(failed)
            words = np.array(
                [str(values[i]).strip().lower() in _NONFINITE_WORDS for i in idx], dtype=bool
            )
            nonfinite[idx[words]] = True
            failed[idx[words]] = False
        if failed.any():
            bad = values[failed]
            problems.add_rows(
                "not_numeric",
                rows[failed],
                column,
                lambda k, r: f"Row {r}, {column}: {_show(bad[k])} is not a number.",
            )
        if nonfinite.any():
            bad_nf = values[nonfinite]
            problems.add_rows(
                "not_finite",
                rows[nonfinite],
                column,
                lambda k, r: f"Row {r}, {column}: {_show(bad_nf[k])} is not a finite number.",
            )
        out = np.where(failed | nonfinite, np.nan, num)
    if not empty_ok and empty.any():
        problems.add_rows(
            "missing_value",
            rows[empty],
            column,
            lambda k, r: f"Row {r}, {column}: the value is empty.",
        )
    return out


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


def _read_csv(
    buf: bytes, raise_parser: bool = False, header: int | None = None, **kw: object
) -> pd.DataFrame:
    try:
        return pd.read_csv(
            io.BytesIO(buf),
            header=header,
            skip_blank_lines=False,
            keep_default_na=False,
            na_values=[""],
            engine="c",
            encoding="utf-8",
            **kw,  # type: ignore[arg-type]
        )
    except pd.errors.ParserError as e:
        if raise_parser:
            raise
        if "EOF inside string" in str(e):
            raise fail(
                "unreadable",
                'The file could not be read as CSV: a quoted value (starting with ") is never '
                "closed. Remove the stray quote character.",
            ) from None
        raise fail(
            "unreadable",
            f"The file could not be read as CSV ({str(e).strip().splitlines()[0][:200]}).",
        ) from None
    except (pd.errors.EmptyDataError, ValueError, UnicodeDecodeError, OverflowError) as e:
        raise fail(
            "unreadable",
            f"The file could not be read as CSV ({str(e).splitlines()[0][:200]}).",
        ) from None


def _align(df: pd.DataFrame, lines: Lines, first: int) -> int:
    """Number of lines the frame covers; checks it matches the line scan."""
    expected = lines.count - first
    n = len(df)
    if n == expected:
        return n
    if n < expected and not lines.nfields[first + n :].any():
        return n  # trailing blank lines the parser did not report
    raise fail(
        "unreadable",
        "The file's lines could not be matched to its rows (a quoted value spanning lines?). "
        "Remove line breaks and unbalanced quotes inside values.",
    )


def _line_start(buf: bytes, k: int) -> int:
    """Byte offset where 0-based line ``k`` starts (len(buf) when past the end)."""
    pos = 0
    for _ in range(k):
        nxt = buf.find(b"\n", pos)
        if nxt < 0:
            return len(buf)
        pos = nxt + 1
    return pos


def _read_body(
    buf: bytes, body_start: int, delim: str, hn: int, hm: HeaderMap, dtype: dict[int, type[str]]
) -> tuple[pd.DataFrame, np.ndarray, np.ndarray, np.ndarray]:
    """Parse the data lines (from byte ``body_start``); return the frame and
    per-row blank / wrong-field-count masks.

    Fast path (every column mapped, no quotes): pandas parses all columns and
    itself rejects rows with too many fields; a single delimiter count over the
    bytes then proves no row has too few. Anything else takes the full path: a
    vectorised per-line field count, then pandas on the mapped columns only.
    """
    opts: dict[str, Any] = {"sep": delim}
    if delim == ";" and buf.find(b",", body_start) >= 0:
        opts["decimal"] = ","  # European spreadsheets: 0,05;30;...
    if len(hm.fields) == hn and buf.find(b'"', body_start) < 0:
        a = np.frombuffer(buf, dtype=np.uint8, offset=body_start)
        try:
            if body_start and buf[:body_start].count(b"\n") == 1:
                # header on line 1: let the parser skip it, no copy of the body
                df = _read_csv(
                    buf, header=0, names=list(range(hn)), dtype=dtype, raise_parser=True, **opts
                )
            else:
                df = _read_csv(
                    buf[body_start:],
                    names=list(range(hn)),
                    **opts,
                    dtype=dtype,
                    raise_parser=True,
                )
        except pd.errors.ParserError:
            df = None
        if df is not None:
            n_lines = int(np.count_nonzero(a == 10)) + (1 if buf[-1:] != b"\n" else 0)
            tcol = df[hm.fields["time_s"]]
            if (
                len(df) == n_lines
                and not tcol.isna().any()
                and int(np.count_nonzero(a == ord(delim))) == (hn - 1) * n_lines
            ):
                z = np.zeros(n_lines, dtype=bool)
                return df, z, z.copy(), np.full(n_lines, hn, dtype=np.int64)
    body = buf[body_start:]
    lines = line_table(body, delim)
    nf = lines.nfields
    blank = nf == 0
    wrong = ~blank & (nf != hn)
    if wrong.any():
        cand = np.flatnonzero(wrong)
        ws = _blank_lines(body, lines, cand)
        blank[cand[ws]] = True
        wrong[cand[ws]] = False
    maxf = int(max(hn, int(nf.max()) if nf.shape[0] else hn))
    df = _read_csv(
        body,
        names=list(range(maxf)),
        usecols=sorted(hm.fields.values()),
        dtype=dtype,
        **opts,
    )
    n = _align(df, lines, 0)
    return df, blank[:n], wrong[:n], nf[:n]


def _blank_lines(buf: bytes, lines: Lines, idx: np.ndarray) -> np.ndarray:
    """Which of the given lines are whitespace-only."""
    return np.array([not lines.text(buf, int(i)).strip(" \t\r\x00") for i in idx], dtype=bool)


# ---------------------------------------------------------------- header formats


def read_header_table(
    buf: bytes, first: int, header: str, meta: UploadMeta, problems: Problems, warnings: Problems
) -> Table:
    delim = sniff_delimiter(header)
    names = split_header(header, delim)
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

    for i in hm.unmapped:
        warnings.add(
            "unmapped_column",
            f"The column {names[i]!r} is not used (not a known column name).",
            None,
            names[i],
        )
    if hm.hand:
        warnings.add(
            "hand_columns_ignored",
            f"{len(hm.hand)} hand-controller columns (e.g. {names[hm.hand[0]]!r}) are ignored; "
            "only the elbow is analysed.",
        )

    hn = len(names)
    body_start = _line_start(buf, first + 1)
    if _NON_SPACE.search(buf, body_start) is None:
        raise fail("header_only", "The file has a header row but no data rows.", row=hdr_row)
    dtype = {hm.fields[f]: str for f in TEXT if f in hm.fields}
    df, blank, wrong, nf = _read_body(buf, body_start, delim, hn, hm, dtype)
    n = len(df)
    if blank.all():
        raise fail("header_only", "The file has a header row but no data rows.", row=hdr_row)
    line_no = np.arange(first + 2, first + 2 + n, dtype=np.int64)  # 1-based file lines
    if wrong.any():
        bad_nf = nf[wrong]
        problems.add_rows(
            "field_count",
            line_no[wrong],
            None,
            lambda k, r: f"Row {r} has {bad_nf[k]} values but the header has {hn} columns.",
        )
    keep = ~(blank | wrong)

    if "device_type" in hm.fields:
        dev_codes, dev_labels = _text_codes(df[hm.fields["device_type"]].to_numpy(), " \t\x00")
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
        v = df[hm.fields[f]].to_numpy()
        return v if everything else v[sel]

    cols: dict[str, np.ndarray] = {}
    colnames = {f: hm.column(f) for f in hm.fields}
    for f in REQUIRED:
        cols[f] = to_float(col(f), rows, colnames[f], problems)
    for f, metav in (
        ("biceps_threshold", meta.biceps_threshold),
        ("triceps_threshold", meta.triceps_threshold),
    ):
        if f in hm.fields:
            v = to_float(col(f), rows, colnames[f], problems, empty_ok=metav is not None)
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
            cols[f] = to_float(col(f), rows, colnames[f], problems, empty_ok=True)

    t = Table(fmt, rows, cols, colnames)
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


def raise_missing_thresholds(problems: Problems, missing: list[str]) -> None:
    which = " and ".join(missing)
    problems.add(
        "missing_thresholds",
        f"The file has no {which} column and the upload gives none: give the biceps and "
        "triceps threshold pair with the upload (biceps_threshold and triceps_threshold).",
        None,
        missing[0],
    )


# ---------------------------------------------------------------- raw stream logs

_K_BLANK, _K_E, _K_OTHER, _K_NUMBER, _K_GAINS, _K_BAD = range(6)


def _param_range_message(f: str, vals: np.ndarray) -> Callable[[int, int], str]:
    def msg(k: int, r: int) -> str:
        return f"Row {r}: the {f.replace('_', ' ')} {float(vals[k]):g} is outside 0-100."

    return msg


def read_raw(buf: bytes, meta: UploadMeta, problems: Problems, warnings: Problems) -> Table:
    lines = line_table(buf, ",", quoted=False)
    nf_all = lines.nfields
    maxf = int(max(RAW_DATA_FIELDS, int(nf_all.max())))
    df = _read_csv(
        buf,
        sep=",",
        names=list(range(maxf)),
        usecols=list(range(RAW_DATA_FIELDS)),
        dtype={0: str},
        quoting=csv.QUOTE_NONE,
        skipinitialspace=True,
    )
    n = _align(df, lines, 0)
    nf = nf_all[:n]
    line_no = np.arange(1, n + 1, dtype=np.int64)

    codes, uniques = pd.factorize(df[0], use_na_sentinel=True)
    kinds = np.empty(len(uniques) + 1, dtype=np.int8)
    kinds[-1] = _K_BLANK
    gains_b = np.full(len(uniques) + 1, np.nan)
    gains_t = np.full(len(uniques) + 1, np.nan)
    for i, u in enumerate(uniques):
        s = str(u).strip(" \t\x00\r")
        if not s:
            kinds[i] = _K_BLANK
        elif len(s) == 1 and s.isalpha():
            kinds[i] = _K_E if s.upper() == "E" else _K_OTHER
        elif is_number(s):
            kinds[i] = _K_NUMBER
        else:
            parts = s.split()
            if len(parts) == 2 and all(is_number(p) for p in parts):
                kinds[i] = _K_GAINS
                gains_b[i], gains_t[i] = float(parts[0]), float(parts[1])
            else:
                kinds[i] = _K_BAD
    kind = kinds[codes]

    bad = kind == _K_BAD
    if bad.any():
        problems.add_rows(
            "unrecognised_line",
            line_no[bad],
            None,
            lambda k, r: (
                f"Row {r} is neither a data row (E/H,...), a gains line nor a "
                "Dual Mode parameter line."
            ),
        )
    is_num = kind == _K_NUMBER
    param = is_num & (nf == RAW_PARAM_FIELDS)
    bad_param = is_num & (nf != RAW_PARAM_FIELDS)
    if bad_param.any():
        v = nf[bad_param]
        problems.add_rows(
            "field_count",
            line_no[bad_param],
            None,
            lambda k, r: (
                f"Row {r} looks like a Dual Mode parameter line but has {v[k]} values; "
                f"it must have {RAW_PARAM_FIELDS}."
            ),
        )
    gains = (kind == _K_GAINS) & (nf == 1)
    bad_gains = (kind == _K_GAINS) & (nf != 1)
    if bad_gains.any():
        problems.add_rows(
            "unrecognised_line",
            line_no[bad_gains],
            None,
            lambda k, r: f"Row {r} is not a valid gains line (two numbers separated by a space).",
        )
    data = (kind == _K_E) | (kind == _K_OTHER)
    short = data & (nf < RAW_DATA_FIELDS)
    if short.any():
        v = nf[short]
        problems.add_rows(
            "field_count",
            line_no[short],
            None,
            lambda k, r: (
                f"Row {r} has {v[k]} values; a data row needs at least {RAW_DATA_FIELDS} "
                "(device_type, time, tricep_emg, bicep_emg, tricep_effort, bicep_effort, "
                "joint_position, battery_current, sync_bit)."
            ),
        )
    elbow = (kind == _K_E) & ~short
    if not elbow.any():
        if problems:
            problems.raise_if_any()
        if data.any():
            raise fail("no_elbow_rows", "The file has no elbow rows (device_type E).")
        raise fail(
            "header_only",
            "The file has settings lines but no data rows.",
        )

    # thresholds from the latest parameter line before each row
    prow = line_no[param]
    th: dict[str, np.ndarray] = {}
    for f, c in RAW_PARAM_COLS.items():
        v = np.full(n, np.nan)
        if param.any():
            v[param] = to_float(df[c].to_numpy()[param], prow, f, problems)
            out = (v < 0) | (v > 100)
            if out.any():
                vals = v[out]
                problems.add_rows(
                    "out_of_range",
                    line_no[out],
                    f,
                    _param_range_message(f, vals),
                )
                v[out] = np.nan  # reported once, at the parameter line
        th[f] = v
    last = np.maximum.accumulate(np.where(param, np.arange(n), -1))
    glast = np.maximum.accumulate(np.where(gains, np.arange(n), -1))

    rows = line_no[elbow]
    lp = last[elbow]
    cols: dict[str, np.ndarray] = {}
    colnames = {
        f: f
        for f in (
            "time_s",
            "angle_deg",
            "biceps_effort",
            "triceps_effort",
            "biceps_threshold",
            "triceps_threshold",
            "biceps_gain",
            "triceps_gain",
        )
    }
    for f, c in RAW_COLS.items():
        cols[f] = to_float(df[c].to_numpy()[elbow], rows, f, problems)
    before = lp < 0
    for f, metav in (
        ("biceps_threshold", meta.biceps_threshold),
        ("triceps_threshold", meta.triceps_threshold),
    ):
        v = th[f][np.maximum(lp, 0)]
        if before.any():
            if metav is None:
                continue
            v = np.where(before, float(metav), v)
        cols[f] = v
    if before.any() and (meta.biceps_threshold is None or meta.triceps_threshold is None):
        first_row = int(rows[before][0])
        problems.add(
            "missing_thresholds",
            f"{int(before.sum())} data rows (the first at row {first_row}) come before any Dual Mode "
            "parameter line and the upload gives no thresholds: give the biceps and triceps "
            "threshold pair with the upload (biceps_threshold and triceps_threshold).",
            first_row,
            "biceps_threshold",
        )
    gl = glast[elbow]
    gcodes = codes[np.maximum(gl, 0)]
    has_g = gl >= 0
    if has_g.any():
        cols["biceps_gain"] = np.where(has_g, gains_b[gcodes], np.nan)
        cols["triceps_gain"] = np.where(has_g, gains_t[gcodes], np.nan)
    return Table("raw", rows, cols, colnames)
