"""The resting band of one muscle per episode, from the data only (package doc, "Resting band")."""

from __future__ import annotations

from statistics import NormalDist

import numpy as np

from models.outcomes.registry import (
    EFFORT_LEVELS,
    LOW_DRIVE_RANGE,
    LOW_DRIVE_SHARE,
    MIN_REST_SPREAD,
    REST_BAND_SPREADS,
    REST_LOW_QUANTILE,
    REST_QUANTILE,
    WELL_ABOVE_SPREADS,
)


def _z(q: float) -> float:
    """Standard normal quantile."""
    return NormalDist().inv_cdf(q)


def effort_quantiles(
    effort: np.ndarray, base: np.ndarray, nep: int, qs: tuple[float, ...]
) -> list[np.ndarray]:
    """Per episode, the whole-unit quantiles ``qs`` of one muscle's effort (the lowest level
    whose cumulative share reaches q).  ``base``: ``episode * EFFORT_LEVELS`` per sample."""
    lvl = effort.astype(np.intp)  # whole units (device efforts are whole numbers)
    np.minimum(lvl, EFFORT_LEVELS - 1, out=lvl)
    np.maximum(lvl, 0, out=lvl)
    lvl += base
    hist = np.bincount(lvl, minlength=nep * EFFORT_LEVELS)
    cdf = np.cumsum(hist.reshape(nep, EFFORT_LEVELS), axis=1)
    total = cdf[:, -1]
    return [np.argmax(cdf >= q * total[:, None], axis=1).astype(float) for q in qs]


def rest_levels(
    effort: np.ndarray, base: np.ndarray, nep: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per episode: (rest level, upper edge of the resting band, "well above rest" level).

    ``base``: ``episode * EFFORT_LEVELS`` per sample.  See the package doc ("Resting band").
    """
    q_hi, q_lo = effort_quantiles(effort, base, nep, (REST_QUANTILE, REST_LOW_QUANTILE))
    zh, zl = _z(REST_QUANTILE), _z(REST_LOW_QUANTILE)
    spread = np.maximum((q_hi - q_lo) / (zh - zl), MIN_REST_SPREAD)
    med = q_hi - zh * spread
    return med, med + REST_BAND_SPREADS * spread, med + WELL_ABOVE_SPREADS * spread


def low_drive_cut(effort: np.ndarray, base: np.ndarray, nep: int) -> np.ndarray:
    """Per episode: the effort below which a muscle counts as not driving (the registry's
    ``low_drive_motion``): ``LOW_DRIVE_SHARE`` of the way up its own range in the episode,
    from its ``LOW_DRIVE_RANGE`` quantiles (a range of at least one unit).  ``base``: as
    for :func:`effort_quantiles`."""
    lo, hi = effort_quantiles(effort, base, nep, LOW_DRIVE_RANGE)
    return lo + LOW_DRIVE_SHARE * np.maximum(hi - lo, 1.0)


def undriven_steps(
    step: np.ndarray, biceps_low: np.ndarray, triceps_low: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per step: (a flexion while the biceps is not driving, an extension while the triceps is
    not), from each step's angle change and the muscles' low-drive flags at its source
    sample: the rule of ``low_drive_motion``, for the metric and the clinical reward alike."""
    return (step > 0) & biceps_low, (step < 0) & triceps_low


def episode_base(counts: np.ndarray) -> np.ndarray:
    """``episode * EFFORT_LEVELS`` per sample of episodes of ``counts`` samples end to end."""
    return np.repeat(np.arange(counts.size, dtype=np.intp) * EFFORT_LEVELS, counts)


def resting_bands(
    effort: np.ndarray, starts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: (inside its episode's resting band, well above its episode's rest level).

    ``effort`` holds one muscle's samples of episodes stored end to end
    (``starts``: each episode's first index; None for one episode).  The same
    resting band as the metrics (package doc, "Resting band"), for callers
    that need it per sample (the clinical reward of ``models.rewards``).
    """
    e, counts = _end_to_end(effort, starts)
    if e.size == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    _, rest, well = rest_levels(e, episode_base(counts), counts.size)
    return e <= np.repeat(rest, counts), e > np.repeat(well, counts)


def low_drive(effort: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
    """Per sample: the muscle is not driving (below its episode's ``low_drive_cut``).

    Episodes end to end as for :func:`resting_bands`; the rule of ``low_drive_motion``,
    for callers that need it per sample (the clinical reward of ``models.rewards``).
    """
    e, counts = _end_to_end(effort, starts)
    if e.size == 0:
        return np.zeros(0, dtype=bool)
    return e < np.repeat(low_drive_cut(e, episode_base(counts), counts.size), counts)


def _end_to_end(effort: np.ndarray, starts: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """One muscle's samples of episodes stored end to end, as floats, and each episode's
    sample count (``starts``: each episode's first index; None for one episode)."""
    e = np.asarray(effort, dtype=np.float64).reshape(-1)
    st = np.zeros(1, dtype=np.intp) if starts is None else np.asarray(starts, dtype=np.intp)
    return e, np.diff(np.append(st, e.size))
