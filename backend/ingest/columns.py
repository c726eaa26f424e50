"""Numeric columns: the columnar :class:`Table` every format is read into, text to float64
with a problem per bad cell, and the pandas C-engine reader both header and raw formats use.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pandas as pd

from backend.ingest.problems import Problems, fail
from backend.ingest.text import Lines
from models.episode import CHANNEL_LABELS

NONFINITE_WORDS = {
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


@dataclass
class Table:
    """Elbow rows of one file, as float64 columns, with their file line numbers."""

    format: str
    rows: np.ndarray  # int32 (int64 past 2**31 lines), 1-based file line of each row
    cols: dict[str, np.ndarray]  # canonical numeric field -> float64 (NaN where invalid)
    colnames: dict[str, str]  # canonical field -> column name for messages
    task_codes: np.ndarray | None = None  # int64 index into task_labels, per row
    task_labels: list[str] = field(default_factory=list)
    episode_codes: np.ndarray | None = None  # int64 per row, when the file has an episode column
    channels: dict[str, np.ndarray] = field(default_factory=dict)  # optional, models.CHANNELS
    data_rows: int = 0  # data rows read (elbow or not, damaged or not): the 1% ceiling's base

    def drop(self, bad_rows: np.ndarray) -> Table:
        """The table without the rows whose file line is in ``bad_rows``."""
        keep = ~np.isin(self.rows, bad_rows)
        if keep.all():
            return self
        return Table(
            self.format,
            self.rows[keep],
            {f: v[keep] for f, v in self.cols.items()},
            self.colnames,
            None if self.task_codes is None else self.task_codes[keep],
            self.task_labels,
            None if self.episode_codes is None else self.episode_codes[keep],
            {f: v[keep] for f, v in self.channels.items()},
            self.data_rows,
        )


def line_numbers(first: int, n: int) -> np.ndarray:
    """File lines ``first .. first + n - 1``: int32, half the memory of int64 (a table holds
    one per row through ingestion), int64 only for a file past 2**31 lines."""
    dtype = np.int32 if first + n < 2**31 else np.int64
    return np.arange(first, first + n, dtype=dtype)


def _show(v: object) -> str:
    s = str(v)
    return repr(s if len(s) <= 24 else s[:24] + "...")


def _not_a(column: str, what: str, value: object, row: int) -> str:
    return f"Row {row}, {column}: {_show(value)} is not {what}."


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
                [str(values[i]).strip().lower() in NONFINITE_WORDS for i in idx], dtype=bool
            )
            nonfinite[idx[words]] = True
            failed[idx[words]] = False
        for code, where, what in (
            ("not_numeric", failed, "a number"),
            ("not_finite", nonfinite, "a finite number"),
        ):
            problems.add_where(
                code,
                where,
                rows,
                column,
                partial(_not_a, column, what),
                values,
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


# accepted spellings of the annotation labels (case-insensitive) -> stored code; the
# writers write CHANNEL_LABELS, which are among them
_LABEL_CODES: dict[str, dict[str, float]] = {
    "intention": {
        "no": 0.0,
        "none": 0.0,
        "bicep": 1.0,
        "biceps": 1.0,
        "tricep": 2.0,
        "triceps": 2.0,
    },
    **{
        f: {"false": 0.0, "0": 0.0, "no": 0.0, "true": 1.0, "1": 1.0, "yes": 1.0}
        for f in ("fighting", "tuning_needed")
    },
}


def to_label_codes(
    values: np.ndarray, rows: np.ndarray, field_name: str, column: str, problems: Problems
) -> np.ndarray:
    """An annotation column as float64 codes (``models.episode.CHANNEL_LABELS``); NaN
    where empty, ``unknown_label`` for any other word."""
    codes = _LABEL_CODES[field_name]
    uniq, inv = np.unique(
        pd.Series(values, dtype=object).fillna("").astype(str), return_inverse=True
    )
    table = np.full(len(uniq), np.nan)
    unknown = np.zeros(len(uniq), dtype=bool)
    for i, u in enumerate(uniq.tolist()):
        w = u.strip().lower()
        if w in codes:
            table[i] = codes[w]
        elif w:
            unknown[i] = True
    allowed = ", ".join(CHANNEL_LABELS[field_name])
    problems.add_where(
        "unknown_label",
        unknown[inv],
        rows,
        column,
        lambda v, r: f"Row {r}, {column}: {_show(v)} is not one of {allowed}.",
        values,
    )
    return table[inv]


#: a column of the file as parsed: float64, or object (text, or cells that are no number)
Columns = dict[int, np.ndarray]

#: rows parsed at a time by :func:`read_float_columns`
CHUNK_ROWS = 1 << 16  # the parser's buffers for a chunk are its own (~9 MB at 1 << 17)


def frame_columns(df: pd.DataFrame) -> Columns:
    """The frame's columns as arrays (no copy for numeric columns)."""
    return {int(c): df[c].to_numpy() for c in df.columns}


def implicit_index(df: pd.DataFrame) -> bool:
    """Whether pandas took a file's leading field as the frame's index: what it does,
    instead of refusing the row, when the first row it reads has one field more than the
    names (its other rows then shift into the wrong columns or come out short)."""
    return not isinstance(df.index, pd.RangeIndex)


def read_float_columns(
    buf: bytes, rows: int, text: set[int], header: int | None = None, **kw: object
) -> Columns | None:
    """Parse ``buf`` (``rows`` data lines) straight into one float64 array per column
    (``text``: the columns kept as text), a chunk of rows at a time, so that no parsed
    frame or chunk concatenation outlives its chunk.

    None when this fast reading does not apply: a cell that is not a number (the caller
    reads the file again and reports each such cell), a row too many or too long (pandas'
    ``ParserError``), a first row too long (:func:`implicit_index`).
    """
    names = kw["names"]
    assert isinstance(names, list)
    dtype = {c: (str if c in text else np.float64) for c in names}
    out: Columns = {c: np.empty(rows, dtype=object if c in text else np.float64) for c in names}
    pos = 0
    try:
        # low_memory=False: a chunk is parsed in one piece, not in pieces joined again
        with _reader(
            buf, header, dtype=dtype, chunksize=CHUNK_ROWS, low_memory=False, **kw
        ) as chunks:
            for df in chunks:
                k = len(df)
                if pos + k > rows or implicit_index(df):
                    return None
                for c in names:
                    out[c][pos : pos + k] = df[c].to_numpy()
                pos += k
    except (ValueError, pd.errors.ParserError):  # ParserError is a ValueError
        return None
    if pos != rows:
        return None
    return out


def _reader(buf: bytes, header: int | None, **kw: object):  # noqa: ANN202 - pandas' reader
    return pd.read_csv(
        io.BytesIO(buf),
        header=header,
        skip_blank_lines=False,
        keep_default_na=False,
        na_values=[""],
        engine="c",
        encoding="utf-8",
        **kw,  # type: ignore[call-overload]
    )


def read_csv(
    buf: bytes, raise_parser: bool = False, header: int | None = None, **kw: object
) -> pd.DataFrame:
    try:
        return _reader(buf, header, **kw)
    except pd.errors.ParserError as e:
        if raise_parser:
            raise
        if "EOF inside string" in str(e):
            raise fail(
                "unreadable",
                'The file could not be read as CSV: a quoted value (starting with ") is never '
                "closed. Remove the stray quote character.",
            ) from None
        raise fail("unreadable", _UNREADABLE) from None
    except (pd.errors.EmptyDataError, ValueError, UnicodeDecodeError, OverflowError):
        raise fail("unreadable", _UNREADABLE) from None


# The parser's own words (e.g. "Too many columns specified") never reach the user.
_UNREADABLE = (
    "The file could not be read as CSV: its rows do not split into the header's columns. "
    "Check the delimiter and remove quotes or line breaks inside values."
)


def align(df: pd.DataFrame, lines: Lines, first: int) -> int:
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
