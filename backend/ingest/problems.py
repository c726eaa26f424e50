"""Collecting problems (errors or warnings) with a cap per code and column."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from backend.ingest.types import IngestError, Problem

# At most this many problems are listed per (code, column); the rest are
# summarised in one extra problem, so a broken 1M-row file gives a short list.
CAP = 50
#: and at most this many in all (a wide file broken in every column)
TOTAL_CAP = 200


class Problems:
    def __init__(self, cap: int = CAP) -> None:
        self.cap = cap
        self.items: list[Problem] = []
        self._counts: dict[tuple[str, str | None], int] = {}
        self._rows: list[np.ndarray] = []  # every row named, listed or not

    def __bool__(self) -> bool:
        return bool(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def add(
        self, code: str, message: str, row: int | None = None, column: str | None = None
    ) -> None:
        key = (code, column)
        n = self._counts.get(key, 0)
        self._counts[key] = n + 1
        if row is not None:
            self._rows.append(np.array([row], dtype=np.int64))
        if n < self.cap:
            self.items.append(Problem(code, message, _int(row), column))
        elif n == self.cap:
            # placeholder, rewritten by finish()
            self.items.append(Problem(code, "", None, column))

    def add_rows(
        self,
        code: str,
        rows: np.ndarray,
        column: str | None,
        message: Callable[[int, int], str],
    ) -> None:
        """One problem per row in ``rows`` (file line numbers), capped.

        ``message(k, row)`` builds the text for the k-th offending row; it is
        called for the listed rows only.
        """
        n = int(rows.shape[0])
        if n == 0:
            return
        self._rows.append(np.asarray(rows, dtype=np.int64))
        key = (code, column)
        already = self._counts.get(key, 0)
        room = max(self.cap - already, 0)
        for k in range(min(n, room)):
            r = int(rows[k])
            self.items.append(Problem(code, message(k, r), r, column))
        self._counts[key] = already + n
        if already + n > self.cap and already <= self.cap:
            self.items.append(Problem(code, "", None, column))

    def add_where(
        self,
        code: str,
        where: np.ndarray,
        rows: np.ndarray,
        column: str | None,
        message: Callable[[Any, int], str],
        values: np.ndarray | None = None,
    ) -> None:
        """``add_rows`` for the rows where the mask ``where`` holds (nothing where none does).

        ``message(value, row)`` gets the row's entry of ``values`` (``None`` without them).
        """
        if not where.any():
            return
        picked = values[where] if values is not None else None
        self.add_rows(
            code,
            rows[where],
            column,
            lambda k, r: message(None if picked is None else picked[k], r),
        )

    def extend(self, other: Problems) -> None:
        """Add every problem of ``other`` (its cap summaries included)."""
        self._rows.extend(other._rows)
        for p in other.finish():
            key = (p.code, p.column)
            self._counts[key] = self._counts.get(key, 0) + 1
            self.items.append(p)

    def rows(self) -> np.ndarray:
        """Every row named by a problem, the ones past the cap included (sorted, unique)."""
        return np.unique(np.concatenate([np.zeros(0, np.int64), *self._rows]))

    def finish(self) -> list[Problem]:
        """The list, with the "and N more" summaries filled in, at most ``TOTAL_CAP``
        problems and then one counting the rest."""
        out = self._finish()
        if len(out) <= TOTAL_CAP:
            return out
        rest = len(out) - TOTAL_CAP
        summary = Problem(
            "more_problems", f"... and {rest} more problems not listed ({len(out)} in all)."
        )
        return [*out[:TOTAL_CAP], summary]

    def _finish(self) -> list[Problem]:
        out: list[Problem] = []
        for p in self.items:
            if p.message == "" and p.row is None:
                total = self._counts[(p.code, p.column)]
                more = total - self.cap
                where = f" in column {p.column}" if p.column else ""
                out.append(
                    Problem(
                        p.code,
                        f"... and {more} more rows{where} with the same problem ({p.code}); "
                        f"{total} in all.",
                        None,
                        p.column,
                    )
                )
            else:
                out.append(p)
        return out

    def raise_if_any(self, status: int = 422) -> None:
        if self.items:
            raise IngestError(self.finish(), status=status)


def _int(v: int | None) -> int | None:
    return None if v is None else int(v)


def fail(code: str, message: str, row: int | None = None, column: str | None = None) -> IngestError:
    return IngestError([Problem(code, message, row, column)])


def warn_truncated(warnings: Problems, row: int, nfields: int, needed: int) -> None:
    """The warning for a short last row (a recording stopped mid-write), which is dropped."""
    warnings.add(
        "truncated_row",
        f"Row {row}, the last one, has {nfields} of {needed} values (the recording stopped "
        "mid-write): it is left out.",
        row,
    )
