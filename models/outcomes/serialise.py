"""An episode's outcomes as a value (``EpisodeOutcomes``) and in the forms stored and served.

``EpisodeOutcomes.as_dict()`` is the JSON-ready form the store keeps;
``movement_tables`` / ``movement_arrays`` give many episodes' per-movement tables
columnar, converting each ``outcomes_many`` batch's columns once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.outcomes.registry import MOVEMENT_COLUMNS, OUTCOMES_VERSION


@dataclass
class EpisodeOutcomes:
    """One episode's outcomes.

    ``metrics``: ``{name: float | None}`` for every name in ``METRIC_NAMES``;
    ``flexion`` / ``extension``: the same for the metrics with ``per_direction``;
    ``movements``: the per-movement table, columnar (``MOVEMENT_COLUMNS`` -> array;
    ``direction`` and ``driving_muscle`` are string arrays, NaN marks a value that
    cannot be computed; ``movement_records()`` gives rows with ``None`` instead).
    """

    metrics: dict[str, float | None]
    flexion: dict[str, float | None]
    extension: dict[str, float | None]
    #: the batch's movement columns and this episode's row range (sliced on first use)
    _columns: dict[str, np.ndarray] = field(repr=False)
    _rows: tuple[int, int] = field(repr=False)
    outcomes_version: int = OUTCOMES_VERSION

    @property
    def movements(self) -> dict[str, np.ndarray]:
        lo, hi = self._rows
        return {c: self._columns[c][lo:hi] for c in MOVEMENT_COLUMNS}

    @property
    def movement_count(self) -> int:
        return self._rows[1] - self._rows[0]

    def movement_records(self) -> list[dict[str, Any]]:
        cols = [(c, self.movements[c]) for c in MOVEMENT_COLUMNS]
        n = len(self.movements["start_s"])
        return [{c: _py(v[i]) for c, v in cols} for i in range(n)]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"outcomes_version", "metrics", "flexion", "extension", "movements"}``."""
        return {
            "outcomes_version": self.outcomes_version,
            "metrics": dict(self.metrics),
            "flexion": dict(self.flexion),
            "extension": dict(self.extension),
            "movements": self.movement_records(),
        }


def _json_list(values: np.ndarray) -> list[Any]:
    """A column as JSON-ready values: NaN -> None, numpy scalars -> Python."""
    if values.dtype == object:
        return [str(v) for v in values.tolist()]
    if values.dtype == bool:
        return values.tolist()
    out = values.astype(float).tolist()
    if not np.all(np.isfinite(values)):
        out = [v if math.isfinite(v) else None for v in out]
    return out


def _json_array(values: np.ndarray) -> Any:
    """A column in the form a numpy-aware JSON writer writes like ``_json_list``: text as a
    list, numbers as float64."""
    if values.dtype == object:
        return [str(v) for v in values.tolist()]
    if values.dtype == bool:
        return np.ascontiguousarray(values)
    return np.ascontiguousarray(values, dtype=np.float64)


def _per_episode(
    outs: Sequence[EpisodeOutcomes], convert: Callable[[np.ndarray], Any]
) -> list[dict[str, Any]]:
    """Each episode's rows of its batch's columns, every batch's columns converted once."""
    converted: dict[int, dict[str, Any]] = {}
    out = []
    for o in outs:
        cols = converted.get(id(o._columns))
        if cols is None:
            cols = {c: convert(o._columns[c]) for c in MOVEMENT_COLUMNS}
            converted[id(o._columns)] = cols
        lo, hi = o._rows
        out.append({c: cols[c][lo:hi] for c in MOVEMENT_COLUMNS})
    return out


def movement_tables(outs: Sequence[EpisodeOutcomes]) -> list[dict[str, list[Any]]]:
    """Each episode's per-movement table, columnar and JSON-ready (``None`` for NaN).

    Episodes of one ``outcomes_many`` batch share its columns: each is converted once.
    """
    return _per_episode(outs, _json_list)


def movement_arrays(outs: Sequence[EpisodeOutcomes]) -> list[dict[str, Any]]:
    """Each episode's per-movement table as array slices of the batch's columns (text as a
    list, numbers as float64, flags as bool): what a JSON writer with numpy support (the
    backend's ``orjson``) turns into the same text as ``movement_tables`` without a Python
    value per cell (those lists were most of an upload's outcome cost).
    """
    return _per_episode(outs, _json_array)


def _py(v: Any) -> Any:
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating | float):
        return float(v) if math.isfinite(v) else None
    return str(v)
