"""Per pair: each metric's mean and 95% t-interval across the pair's episodes, within the
metric's support (the statistics: ``models.stats``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from models.outcomes.registry import DIRECTIONS, METRICS
from models.outcomes.serialise import EpisodeOutcomes
from models.stats import Support, column_intervals, support_arrays


def _intervals(
    x: np.ndarray, supports: Sequence[Support] | None = None
) -> list[dict[str, float | None]]:
    """``interval`` of each column of ``x`` (episodes x quantities, NaN: no value) with the
    column's support (``supports``, one per column; None: all unbounded), vectorised: the
    same t-interval (``models.stats.column_intervals``), summed by numpy instead of
    ``math.fsum`` (equal to ~1e-15)."""
    lower, upper = support_arrays(supports or [(None, None)] * x.shape[1])
    n, mean, low, high = column_intervals(x, lower, upper)
    out: list[dict[str, float | None]] = []
    for k, m, lo, hi in zip(n.tolist(), mean.tolist(), low.tolist(), high.tolist(), strict=True):
        if k == 0:
            out.append({"mean": None, "ci_low": None, "ci_high": None})
        elif k < 2:
            out.append({"mean": m, "ci_low": None, "ci_high": None})
        else:
            out.append({"mean": m, "ci_low": lo, "ci_high": hi})
    return out


_BY_NAME = {m.name: m for m in METRICS}
_PAIR_COLUMNS = tuple(
    (m.name, d) for m in METRICS for d in ((None, *DIRECTIONS) if m.per_direction else (None,))
)
_PAIR_SUPPORTS = tuple(_BY_NAME[name].support for name, _ in _PAIR_COLUMNS)


def pair_outcomes(
    episodes: Sequence[EpisodeOutcomes | Mapping[str, Any]],
) -> dict[str, dict[str, Any]]:
    """Per metric, the mean and 95% t-interval across one pair's episodes, within the
    metric's support (``Metric.support``: a range of motion's interval never goes below 0).

    Answers ``{name: {"mean", "ci_low", "ci_high", "flexion"?: {...}, "extension"?: {...}}}``
    (``flexion`` / ``extension`` for metrics reported per direction); see
    ``models.stats.interval`` (computed for all metrics at once, the same formula).
    Takes ``EpisodeOutcomes`` or their ``as_dict()`` form (what the store keeps).
    """
    rows = [
        {"metrics": e.metrics, "flexion": e.flexion, "extension": e.extension}
        if isinstance(e, EpisodeOutcomes)
        else e
        for e in episodes
    ]
    x = np.array(
        [[r["metrics" if d is None else d].get(name) for name, d in _PAIR_COLUMNS] for r in rows],
        dtype=float,
    ).reshape(len(rows), len(_PAIR_COLUMNS))
    ivs = iter(_intervals(x, _PAIR_SUPPORTS))
    out: dict[str, dict[str, Any]] = {}
    for name, d in _PAIR_COLUMNS:
        iv = next(ivs)
        if d is None:
            out[name] = iv
        else:
            out[name][d] = iv
    return out
