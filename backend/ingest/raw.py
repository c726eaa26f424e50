"""Raw stream logs: one pandas pass over every line, the lines classified by their first field
(data rows, Dual Mode parameter lines, gains lines).
"""

from __future__ import annotations

import csv
from functools import partial

import numpy as np
import pandas as pd

from backend.ingest.aliases import NUMERIC
from backend.ingest.columns import Table, align, line_numbers, read_csv, to_float
from backend.ingest.detect import RAW_DATA_FIELDS, RAW_PARAM_FIELDS, is_number
from backend.ingest.problems import Problems, fail, warn_truncated
from backend.ingest.text import line_table
from backend.ingest.types import UploadMeta

RAW_COLS = {"time_s": 1, "triceps_effort": 4, "biceps_effort": 5, "angle_deg": 6}
RAW_PARAM_COLS = {"biceps_threshold": 3, "triceps_threshold": 4}
_K_BLANK, _K_E, _K_OTHER, _K_NUMBER, _K_GAINS, _K_BAD = range(6)


def _param_out_of_range(name: str, value: float, row: int) -> str:
    return f"Row {row}: the {name} {float(value):g} is outside 0-100."


def read_raw(
    buf: bytes,
    delim: str,
    meta: UploadMeta,
    problems: Problems,
    bad: Problems,
    warnings: Problems,
) -> Table:
    """The elbow rows of a raw stream log (``delim``: ``","`` or ``" "``, whitespace).

    Damaged data rows go to ``bad`` (skippable, see ``parse``), the rest to ``problems``.
    """
    ws = delim == " "
    lines = line_table(buf, delim, quoted=False)
    nf_all = lines.nfields
    maxf = int(max(RAW_DATA_FIELDS, RAW_PARAM_FIELDS if ws else 0, int(nf_all.max())))
    df = read_csv(
        buf,
        sep=r"\s+" if ws else ",",
        names=list(range(maxf)),
        usecols=list(range(max(RAW_DATA_FIELDS, RAW_PARAM_FIELDS if ws else 0))),
        dtype={0: str},
        quoting=csv.QUOTE_NONE,
        skipinitialspace=True,
    )
    n = align(df, lines, 0)
    nf = nf_all[:n]
    line_no = line_numbers(1, n)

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
    gain_b_row = gains_b[codes]
    gain_t_row = gains_t[codes]
    if ws:
        # the whitespace layout's gains line is two fields
        two = (kind == _K_NUMBER) & (nf == 2)
        if two.any():
            g_b = pd.to_numeric(df[0], errors="coerce").to_numpy(dtype=np.float64)
            g_t = pd.to_numeric(df[1], errors="coerce").to_numpy(dtype=np.float64)
            ok = two & np.isfinite(g_b) & np.isfinite(g_t)
            kind = np.where(ok, _K_GAINS, np.where(two, _K_BAD, kind))
            nf = np.where(ok, 1, nf)
            gain_b_row = np.where(ok, g_b, gain_b_row)
            gain_t_row = np.where(ok, g_t, gain_t_row)

    data = (kind == _K_E) | (kind == _K_OTHER)
    nonblank = np.flatnonzero(kind != _K_BLANK)
    if nonblank.shape[0] > 1:
        final = int(nonblank[-1])
        if data[final] and nf[final] < RAW_DATA_FIELDS:
            warn_truncated(warnings, final + 1, int(nf[final]), RAW_DATA_FIELDS)
            kind = kind.copy()
            kind[final] = _K_BLANK
    bad_line = kind == _K_BAD
    bad.add_where(
        "unrecognised_line",
        bad_line,
        line_no,
        None,
        lambda _, r: (
            f"Row {r} is neither a data row (E/H,...), a gains line nor a Dual Mode parameter line."
        ),
    )
    is_num = kind == _K_NUMBER
    param = is_num & (nf == RAW_PARAM_FIELDS)
    problems.add_where(
        "field_count",
        is_num & (nf != RAW_PARAM_FIELDS),
        line_no,
        None,
        lambda v, r: (
            f"Row {r} looks like a Dual Mode parameter line but has {v} values; "
            f"it must have {RAW_PARAM_FIELDS}."
        ),
        nf,
    )
    gains = (kind == _K_GAINS) & (nf == 1)
    problems.add_where(
        "unrecognised_line",
        (kind == _K_GAINS) & (nf != 1),
        line_no,
        None,
        lambda _, r: f"Row {r} is not a valid gains line (two numbers separated by a space).",
    )
    data = (kind == _K_E) | (kind == _K_OTHER)
    short = data & (nf < RAW_DATA_FIELDS)
    bad.add_where(
        "field_count",
        short,
        line_no,
        None,
        lambda v, r: (
            f"Row {r} has {v} values; a data row needs at least {RAW_DATA_FIELDS} "
            "(device_type, time, tricep_emg, bicep_emg, tricep_effort, bicep_effort, "
            "joint_position, battery_current, sync_bit)."
        ),
        nf,
    )
    elbow = (kind == _K_E) & ~short
    if not elbow.any():
        if problems or bad:
            problems.extend(bad)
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
            problems.add_where(
                "out_of_range",
                out,
                line_no,
                f,
                partial(_param_out_of_range, f.replace("_", " ")),
                v,
            )
            v[out] = np.nan  # reported once, at the parameter line
        th[f] = v
    last = np.maximum.accumulate(np.where(param, np.arange(n), -1))
    glast = np.maximum.accumulate(np.where(gains, np.arange(n), -1))

    rows = line_no[elbow]
    lp = last[elbow]
    cols: dict[str, np.ndarray] = {}
    colnames = {f: f for f in NUMERIC}
    for f, c in RAW_COLS.items():
        cols[f] = to_float(df[c].to_numpy()[elbow], rows, f, bad)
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
    gidx = np.maximum(gl, 0)
    has_g = gl >= 0
    if has_g.any():
        cols["biceps_gain"] = np.where(has_g, gain_b_row[gidx], np.nan)
        cols["triceps_gain"] = np.where(has_g, gain_t_row[gidx], np.nan)
    return Table("raw", rows, cols, colnames, data_rows=int(np.count_nonzero(data | bad_line)))
