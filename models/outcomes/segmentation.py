"""Movement segmentation (package doc, "Movements"): the input checked, the angular speed,
runs of one direction merged across short pauses into movements.

Works on episodes stored end to end in the same arrays (``Layout``: each episode's
first sample); nothing here computes a metric.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.outcomes.registry import MERGE_PAUSE_S, MIN_DURATION_S, ONSET_SPEED_DEG_S


def _as_array(name: str, x: Any, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} samples, time_s has {n}")
    if not math.isfinite(float(a.sum())):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"{name} is not finite at sample {bad}")
    return a


def check_input(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    starts: Any,
    fighting: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The arrays as float64 (``starts`` int64, ``fighting`` bool or None); ``ValueError``
    naming the array for non-finite values, unequal lengths, time not strictly
    increasing within an episode, or bad ``starts``."""
    t = _as_array("time_s", time_s)
    n = t.shape[0]
    a = _as_array("angle_deg", angle_deg, n)
    eb = _as_array("biceps_effort", biceps_effort, n)
    et = _as_array("triceps_effort", triceps_effort, n)
    st = np.asarray(starts, dtype=np.int64).reshape(-1)
    if n == 0:
        if st.size:
            raise ValueError("starts given for empty arrays")
        return t, a, eb, et, st, None
    if st.size == 0 or st[0] != 0 or np.any(np.diff(st) <= 0) or st[-1] >= n:
        raise ValueError("starts must begin at 0 and increase strictly, each below the length")
    back = np.flatnonzero(t[1:] <= t[:-1])
    back = back[~np.isin(back, st[1:] - 1)]
    if back.size:
        raise ValueError(
            f"time_s must increase strictly within an episode (sample {int(back[0]) + 1})"
        )
    f = None
    if fighting is not None:
        fa = np.asarray(fighting)
        if fa.shape != (n,):
            raise ValueError(f"fighting has shape {fa.shape}, time_s has {n} samples")
        if fa.dtype != bool:
            if not np.all(np.isin(fa, (0, 1))):
                raise ValueError("fighting must be boolean (or 0/1)")
            fa = fa.astype(bool)
        f = fa
    return t, a, eb, et, st, f


def check_pressure(pressure: Any, n: int) -> np.ndarray | None:
    """The two pressure channels as float64 ``[2, n]`` (NaN: no reading), or None;
    ``ValueError`` for another shape or an infinite value."""
    if pressure is None:
        return None
    p = np.asarray(pressure, dtype=np.float64)
    if p.shape != (2, n):
        raise ValueError(f"pressure must be 2 channels of {n} samples, got shape {p.shape}")
    if np.isinf(p).any():
        raise ValueError("pressure is infinite at some sample (NaN marks a missing reading)")
    return p


@dataclass(frozen=True)
class Layout:
    """Where each of ``nep`` episodes lies in ``n`` samples stored end to end."""

    n: int
    starts: np.ndarray  # first sample of each episode
    last: np.ndarray  # last sample of each episode
    counts: np.ndarray  # samples per episode
    multi: np.ndarray  # episodes of more than one sample

    @property
    def nep(self) -> int:
        return int(self.starts.shape[0])

    @classmethod
    def of(cls, n: int, starts: np.ndarray) -> Layout:
        ends = np.append(starts[1:], n)  # exclusive
        counts = ends - starts
        return cls(n, starts, ends - 1, counts, counts > 1)


def angular_speed(t: np.ndarray, a: np.ndarray, lay: Layout) -> np.ndarray:
    """Central differences of the angle over time, one-sided at each episode's ends (0 for a
    one-sample episode)."""
    n, starts, last, multi = lay.n, lay.starts, lay.last, lay.multi
    v = np.zeros(n)
    if n > 2:
        np.divide(a[2:] - a[:-2], t[2:] - t[:-2], out=v[1:-1])
    s1, l1 = starts[multi], last[multi]
    v[s1] = (a[s1 + 1] - a[s1]) / (t[s1 + 1] - t[s1])
    v[l1] = (a[l1] - a[l1 - 1]) / (t[l1] - t[l1 - 1])
    v[starts[~multi]] = 0.0
    return v


def direction_signs(v: np.ndarray) -> np.ndarray:
    """+1 above the onset speed (flexion), -1 below minus it (extension), 0 in between (int8)."""
    return (v > ONSET_SPEED_DEG_S).view(np.int8) - (v < -ONSET_SPEED_DEG_S).view(np.int8)


@dataclass(frozen=True)
class Movements:
    """The movements of a batch, in sample order: first and last moving sample, direction
    (+1 flexion, -1 extension), episode and duration (s)."""

    start: np.ndarray
    end: np.ndarray
    direction: np.ndarray
    episode: np.ndarray
    duration: np.ndarray

    @property
    def count(self) -> int:
        return int(self.start.size)


def movements(t: np.ndarray, sgn: np.ndarray, lay: Layout) -> Movements:
    """Runs of one sign split at episode starts, merged across pauses of at most
    ``MERGE_PAUSE_S``, kept when they last at least ``MIN_DURATION_S``."""
    n, starts = lay.n, lay.starts
    change = np.empty(n, dtype=bool)
    change[0] = True
    np.not_equal(sgn[1:], sgn[:-1], out=change[1:])
    change[starts] = True
    rs = np.flatnonzero(change)
    re = np.append(rs[1:], n) - 1
    keep = sgn[rs] != 0
    rs, re = rs[keep], re[keep]
    rdir = sgn[rs].astype(np.int64)
    rep = np.searchsorted(starts, rs, side="right") - 1
    # merge runs of one direction across short pauses
    if rs.size:
        join = np.zeros(rs.size, dtype=bool)
        join[1:] = (
            (rdir[1:] == rdir[:-1])
            & (rep[1:] == rep[:-1])
            & (t[rs[1:]] - t[re[:-1]] <= MERGE_PAUSE_S + 1e-9)
        )
        firsts = np.flatnonzero(~join)
        lasts = np.append(firsts[1:], rs.size) - 1
        rs, re, rdir, rep = rs[firsts], re[lasts], rdir[firsts], rep[firsts]
    dur = t[re] - t[rs]
    keep = dur >= MIN_DURATION_S - 1e-9
    return Movements(rs[keep], re[keep], rdir[keep], rep[keep], dur[keep])


def seg_reduce(ufunc: np.ufunc, x: np.ndarray, s: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``ufunc.reduce(x[s_k : e_k + 1])`` per segment k (segments may touch or overlap)."""
    if s.size == 0:
        return np.empty(0, dtype=x.dtype)
    idx = np.empty(2 * s.size, dtype=np.int64)
    idx[0::2] = s
    idx[1::2] = e + 1
    if idx[-1] >= x.shape[0]:
        idx = idx[:-1]
    return ufunc.reduceat(x, idx)[0::2]
