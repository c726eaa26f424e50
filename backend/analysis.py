"""Per-pair statistics the dashboard draws: traces with 95% bands, and summaries.

Pure numpy on stored arrays; the reward comes from ``models.rewards`` so that
the summary and the learning core share one formula, and range of motion and
SPARC are the stored outcome metrics (``models.outcomes``), not a second definition.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np

from models.episode import ANGLE_ACCEPTED, EFFORT_RANGE, Episode
from models.outcomes import episode_outcomes
from models.rewards import DEFAULT_C, paper_reward
from models.stats import column_intervals

SIGNALS = (("angle", "angle_deg"), ("biceps", "biceps_effort"), ("triceps", "triceps_effort"))
#: The values each signal can take (what an upload accepts, ``models.episode``): a band is
#: its t-interval intersected with them, as the outcome metrics' intervals are.
SIGNAL_SUPPORT = {
    "angle": ANGLE_ACCEPTED,
    "biceps": EFFORT_RANGE,
    "triceps": EFFORT_RANGE,
}
NORMALIZED_POINTS = 101
#: Angular speed above which the arm counts as moving (deg/s); below it, sensor jitter.
MOVING_DEG_S = 5.0


GroupKey = tuple[float, float, float | None, float | None]


def group_by_pair(episodes: Iterable[Episode]) -> dict[GroupKey, list[Episode]]:
    """Episodes keyed by (th_b, th_t, gain_b, gain_t): different gains are never pooled."""
    groups: dict[GroupKey, list[Episode]] = {}
    for e in episodes:
        groups.setdefault(
            (e.biceps_threshold, e.triceps_threshold, e.biceps_gain, e.triceps_gain), []
        ).append(e)
    return dict(
        sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0, kv[0][3] or 0))
    )


def _pair_entry(key: GroupKey, group: Sequence[Episode]) -> dict[str, Any]:
    """The start of a pair's answer (traces and summary alike): its thresholds, gains and count."""
    th_b, th_t, g_b, g_t = key
    return {
        "biceps_threshold": th_b,
        "triceps_threshold": th_t,
        "biceps_gain": g_b,
        "triceps_gain": g_t,
        "episodes": len(group),
    }


def _pad(rows: Sequence[np.ndarray]) -> np.ndarray:
    """Stack 1-D arrays of unequal length into a NaN-padded matrix (episodes x steps)."""
    width = max(len(r) for r in rows)
    out = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def band(
    matrix: np.ndarray, support: tuple[float, float] = (-np.inf, np.inf)
) -> dict[str, np.ndarray]:
    """Mean and 95% t-interval per column, within ``support`` (two episodes far apart give
    t = 12.7: no angle band below the device's range); lo/hi NaN where fewer than 2 rows
    cover it."""
    n, mean, lo, hi = column_intervals(matrix, support[0], support[1])
    return {"mean": mean, "lo": lo, "hi": hi, "n": n}


def downsample(
    step: np.ndarray, bands: Mapping[str, Mapping[str, np.ndarray]], points: int
) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """At most ``points`` contiguous bins of consecutive steps (widths differ by at most one).

    Per bin: ``step`` its middle (the mean of its steps); ``mean`` the mean of the per-step
    means over the bin's steps that have one; ``lo``/``hi`` the envelope of the per-step
    95% intervals (smallest ``lo``, largest ``hi``: the band drawn contains every step's
    interval), NaN when a step of the bin has none; ``n`` the fewest episodes covering a
    step of the bin. Nothing changes when there are no more steps than ``points``.
    """
    width = len(step)
    if width <= points:
        return step, {k: dict(b) for k, b in bands.items()}
    starts = np.arange(points) * width // points  # strictly increasing: width > points
    size = np.diff(np.append(starts, width))
    out: dict[str, dict[str, np.ndarray]] = {}
    for key, b in bands.items():
        mean = b["mean"]
        has = ~np.isnan(mean)
        total = np.add.reduceat(np.where(has, mean, 0.0), starts)
        count = np.add.reduceat(has.astype(np.int64), starts)
        with np.errstate(invalid="ignore", divide="ignore"):
            bin_mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        out[key] = {
            "mean": bin_mean,
            "lo": np.minimum.reduceat(b["lo"], starts),  # NaN propagates: no band in the bin
            "hi": np.maximum.reduceat(b["hi"], starts),
            "n": np.minimum.reduceat(b["n"], starts),
        }
    return np.add.reduceat(step.astype(np.float64), starts) / size, out


def _resample(e: Episode, field: str) -> np.ndarray:
    t = e.time_s
    grid = np.linspace(t[0], t[-1], NORMALIZED_POINTS)
    return np.interp(grid, t, getattr(e, field))


def traces(
    episodes: Iterable[Episode],
    align: Literal["step", "normalized"] = "step",
    decimals: int = 3,
    points: int | None = None,
) -> list[dict]:
    """Per pair: mean and 95% band of angle, biceps and triceps per step (or per % of duration).

    ``points``: at most this many points per pair (:func:`downsample`), for small panels;
    ``steps`` is the number of steps at full resolution either way.
    """
    out = []
    for pair, group in group_by_pair(episodes).items():
        bands = {}
        for name, field in SIGNALS:
            if align == "normalized":
                m = np.vstack([_resample(e, field) for e in group])
            else:
                m = _pad([getattr(e, field) for e in group])
            bands[name] = band(m, SIGNAL_SUPPORT[name])
        width = bands["angle"]["n"].shape[0]
        step = np.linspace(0, 100, NORMALIZED_POINTS) if align == "normalized" else np.arange(width)
        if points is not None:
            step, bands = downsample(step, bands, points)
        entry = _pair_entry(pair, group)
        entry["steps"] = width
        entry["step"] = np.round(step, decimals) if step.dtype.kind == "f" else step
        for name, b in bands.items():
            entry[name] = {k: (np.round(v, decimals) if k != "n" else v) for k, v in b.items()}
        out.append(entry)
    return out


# --- summary metrics -------------------------------------------------------------------

#: Summary fields that are stored outcome metrics (``models.outcomes``): one definition each.
FROM_OUTCOMES = {"range_of_motion_deg": "range_deg", "smoothness_sparc": "sparc"}


def episode_metrics(
    e: Episode, c: float = DEFAULT_C, outcome: Mapping[str, float | None] | None = None
) -> dict[str, float | None]:
    """The summary's per-episode numbers; the summary averages them over a pair's episodes.

    ``outcome``: the episode's stored outcome metrics (``backend.outcomes``); computed
    with ``models.outcomes`` when not given (an episode that is not stored).
    """
    if outcome is None:
        outcome = episode_outcomes(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort).metrics
    reward = paper_reward(
        e.biceps_effort, e.triceps_effort, e.biceps_threshold, e.triceps_threshold, c=c
    )
    dt = np.diff(e.time_s)
    speed = np.abs(np.diff(e.angle_deg)) / np.where(dt > 0, dt, np.nan) if dt.size else dt
    return {
        "biceps_mean": float(np.mean(e.biceps_effort)),
        "triceps_mean": float(np.mean(e.triceps_effort)),
        "range_of_motion_deg": outcome.get(FROM_OUTCOMES["range_of_motion_deg"]),
        "moving_share": float(np.mean(speed > MOVING_DEG_S)) if speed.size else None,
        "smoothness_sparc": outcome.get(FROM_OUTCOMES["smoothness_sparc"]),
        "paper_reward_mean": float(np.mean(reward)),
    }


def summary(
    episodes: Iterable[Episode],
    c: float = DEFAULT_C,
    outcomes: Mapping[Any, Mapping[str, float | None]] | None = None,
) -> list[dict]:
    """Per pair: the mean over its episodes of each episode metric (``None`` where none computes).

    ``outcomes``: stored outcome metrics by episode id
    (``backend.outcomes.queries.metrics_by_episode``).
    """
    outcomes = outcomes or {}
    out = []
    for pair, group in group_by_pair(episodes).items():
        per = [episode_metrics(e, c, outcomes.get(e.id)) for e in group]
        entry = _pair_entry(pair, group)
        for key in per[0]:
            vals = [float(v) for p in per if (v := p[key]) is not None]
            entry[key] = float(np.mean(vals)) if vals else None
        out.append(entry)
    return out
