"""CSV exports of per-pair answers (the summary, the outcomes), safe in spreadsheets; the
routes send them as downloads (``backend.api.responses.download``).

Nested fields are flattened with dots (``rom_deg.mean``, ``rom_deg.flexion.ci_low``), so
a metric with an interval becomes three columns and the same function serves the
outcomes answer.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from typing import Any

from backend.csvsafe import cell


def safe_cell(value: Any) -> str | int | float:
    """One cell: numbers as they are, text through ``backend.csvsafe.cell`` (the one rule).

    (OWASP "CSV Injection": text starting like a formula gets a leading ``'``; the csv
    writer then quotes the cell if it holds a separator or a quote.) ``None`` and NaN
    are empty cells.
    """
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return "" if isinstance(value, float) and not math.isfinite(value) else value
    return cell(str(value))


def flatten(row: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in row.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif isinstance(value, list | tuple):
            out[name] = " ".join(str(v) for v in value)
        else:
            out[name] = value
    return out


def to_csv(rows: Iterable[dict[str, Any]], lead: dict[str, Any] | None = None) -> str:
    """Rows as CSV, columns in first-seen order; ``lead`` columns (e.g. the task) come first."""
    flat = [{**(lead or {}), **flatten(r)} for r in rows]
    columns: list[str] = list(lead or {})
    for r in flat:
        columns += [k for k in r if k not in columns]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n")
    w.writerow([safe_cell(c) for c in columns])
    for r in flat:
        w.writerow([safe_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def summary_csv(task: str, pairs: Sequence[dict[str, Any]]) -> str:
    """The summary answer's pairs as CSV, one row per pair, the task in the first column."""
    return to_csv(pairs, {"task": task})
