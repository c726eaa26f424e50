"""Outcome metrics: what an episode did for the person, from the logged angle and efforts.

Pure numpy; nothing here imports ``backend`` or knows an episode class.  Every
function takes plain arrays (``time_s``, ``angle_deg``, ``biceps_effort``,
``triceps_effort`` and optionally a boolean ``fighting`` annotation), so the same
code serves uploads, the migration, the simulator's validation and notebooks.
Design: ``design/outcomes.md`` ("Outcome metrics", "Validated, not assumed").

Entry points
------------
* ``episode_outcomes(time_s, angle_deg, biceps_effort, triceps_effort, fighting=None)``
  -> ``EpisodeOutcomes`` (metrics, per-direction metrics, per-movement table).
* ``outcomes_many(time_s, angle_deg, biceps_effort, triceps_effort, starts, fighting=None)``
  -> ``list[EpisodeOutcomes]`` for many episodes stored end to end (``starts``: the
  index of each episode's first sample); vectorised, this is the upload path.
* ``segment_movements(...)`` -> the movement table alone (columnar dict of arrays).
* ``pair_outcomes(list_of_EpisodeOutcomes)`` and ``interval(values, support)``: the
  per-pair mean and 95% **Student t-interval** across episodes, intersected with the
  metric's support (the values it can take: a range of motion is never negative).
* ``METRICS`` / ``metric_registry()``: name, unit, direction, definition, reference, support.
* ``OUTCOMES_VERSION``: bump it whenever a definition or constant below changes.

Movements (segmentation)
------------------------
Angular speed ``v`` is the central difference of the angle over time (one-sided at
an episode's ends).  A *run* is a maximal stretch of samples with ``|v| >
ONSET_SPEED_DEG_S`` in one direction (``v > 0`` flexion, the angle increases;
``v < 0`` extension).  Runs of one direction separated by a pause (sub-onset
speed) of at most ``MERGE_PAUSE_S`` are merged; a merged run lasting at least
``MIN_DURATION_S`` (first to last moving sample) is a **movement**.  Its driving
muscle is the biceps for flexion and the triceps for extension (the Dual Mode
device moves the arm in the dominant muscle's direction).  A movement is
**brief** when it lasts less than ``BRIEF_S`` or moves less than ``BRIEF_DEG``:
a blip, not a completed task movement; brief movements are left out of the
per-movement quality metrics.  A **reversal** is a movement opposite to the
previous one, starting within ``REVERSAL_PAUSE_S`` of it and shorter than
``REVERSAL_MAX_S`` (flagged in the table only: counting brief movements or
reversals as unintended motion lowered its rank agreement with the simulator's
truth, because there they are mostly the person's own corrections).  The thresholds
follow the usual kinematic onset criteria (a fixed speed of a few deg/s, or 5-10%
of peak speed, Kwakkel et al. 2019's consensus lists movement time, smoothness,
range and peak speed).

Resting band (per episode and muscle, from the data only)
---------------------------------------------------------
The low tail of a muscle's effort over the episode is read as the low side of its
resting distribution (an alternating task leaves each muscle idle much of the
time): with ``q05`` and ``q01`` its 5th and 1st percentiles (``REST_QUANTILE``,
``REST_LOW_QUANTILE``), the spread is
``s = max((q05 - q01) / (z(0.05) - z(0.01)), MIN_REST_SPREAD)`` and the rest level
``r = q05 - z(0.05) * s`` (``z`` the standard normal quantile).  The resting band is
``effort <= r + REST_BAND_SPREADS * s``; "well above rest" is
``effort > r + WELL_ABOVE_SPREADS * s``.  Efforts are binned to whole units for the
quantiles (device efforts are whole numbers 0..100).  The quantiles and widths were
chosen on the simulator population of seed 1 and reported on seed 2
(``bench/validate_outcomes.py``).

Numbers that cannot be computed (no movement, a constant angle, one sample) are
``None``, never NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any

import numpy as np

from models.episode import ANGLE_ACCEPTED, EFFORT_RANGE

#: Bump on any change of a definition or constant below: stored outcomes are recomputed.
OUTCOMES_VERSION = 1

ONSET_SPEED_DEG_S = 5.0
MIN_DURATION_S = 0.25
MERGE_PAUSE_S = 0.15
BRIEF_S = 0.5
BRIEF_DEG = 5.0
REST_QUANTILE = 0.05
REST_LOW_QUANTILE = 0.01
MIN_REST_SPREAD = 1.5
REST_BAND_SPREADS = 0.5
WELL_ABOVE_SPREADS = 3.0
#: Samples this close to a movement never count as effort without motion.
PUSH_MARGIN_S = 0.5
#: Short reversal: a movement opposite to the previous one, starting within this
#: pause after it and shorter than ``REVERSAL_MAX_S``: a rebound or catch, not a task move.
REVERSAL_PAUSE_S = 0.5
REVERSAL_MAX_S = 0.8
#: Speed peaks counted per movement must reach this share of the movement's peak speed.
PEAK_MIN_SHARE = 0.2
#: SPARC (Balasubramanian et al. 2015) parameters: cut-off 10 Hz, amplitude threshold 0.05;
#: zero padding to 2**(ceil(log2 n) + SPARC_PADLEVEL) samples (the reference uses 4; 2 keeps
#: the per-movement spectra cheap; it moves SPARC of a 1 s minimum-jerk profile at 40 Hz
#: from -1.400 to -1.376).
SPARC_FC_HZ = 10.0
SPARC_AMP_TH = 0.05
SPARC_PADLEVEL = 2

DIRECTIONS = ("flexion", "extension")
_EFFORT_LEVELS = 101

#: The widest angle span a log can hold: the device's 0..135 deg plus the 5 deg of slack
#: either side that uploads accept (``models.episode.ANGLE_ACCEPTED``).
MAX_SPAN_DEG = ANGLE_ACCEPTED[1] - ANGLE_ACCEPTED[0]
#: One muscle's effort in device units (``models.episode.EFFORT_RANGE``).
MAX_EFFORT = EFFORT_RANGE[1]

#: A metric's support: (lowest, highest) value it can take, None on an unbounded side.
Support = tuple[float | None, float | None]


@dataclass(frozen=True)
class Metric:
    """One outcome metric's description, as served with the data."""

    name: str
    unit: str
    direction: str  # "higher" or "lower" is better
    definition: str
    reference: str
    per_direction: bool = True
    #: The values the metric can take, (lower, upper), None: unbounded on that side.  Its
    #: per-pair interval is the t-interval intersected with it (``interval``).
    support: Support = (None, None)

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "unit": self.unit,
            "direction": self.direction,
            "definition": self.definition,
            "reference": self.reference,
            "support": {"lower": self.support[0], "upper": self.support[1]},
        }


_SEG = (
    f"Movements: runs with |angular speed| > {ONSET_SPEED_DEG_S:g} deg/s for >= "
    f"{MIN_DURATION_S:g} s, merged across pauses <= {MERGE_PAUSE_S:g} s"
)

METRICS: tuple[Metric, ...] = (
    Metric(
        "rom_deg",
        "deg",
        "higher",
        "Median excursion (max - min angle) per completed movement "
        f"(not brief: >= {BRIEF_S:g} s and >= {BRIEF_DEG:g} deg).",
        f"Kwakkel et al. 2019 (range of motion); {_SEG}.",
        support=(BRIEF_DEG, MAX_SPAN_DEG),
    ),
    Metric(
        "range_deg",
        "deg",
        "higher",
        "The episode's range of motion: max - min angle over the whole episode.",
        "Kwakkel et al. 2019 (range of motion).",
        per_direction=False,
        support=(0.0, MAX_SPAN_DEG),
    ),
    Metric(
        "excursion_per_min",
        "deg/min",
        "higher",
        "Angle travelled in completed movements per minute (the sum of their excursions "
        "over the episode's duration): range and count together, so an arm that gets "
        "stuck after one large movement scores low.",
        f"Kwakkel et al. 2019 (range of motion, movement count); {_SEG}.",
        support=(0.0, None),
    ),
    Metric(
        "path_per_min",
        "deg/min",
        "higher",
        "Angle travelled per minute, all motion included (the sum of |change of angle| "
        "over the episode's duration): how much the arm moved at all.",
        "Kwakkel et al. 2019 (movement amount); exotune design/outcomes.md (progress).",
        per_direction=False,
        support=(0.0, None),
    ),
    Metric(
        "effort_mean",
        "effort units",
        "lower",
        "Effort spent: the mean over every sample of biceps plus triceps effort, "
        "whether or not the arm moved.",
        "exotune design/outcomes.md (effort spent; the ground truth's effort term).",
        per_direction=False,
        support=(0.0, 2 * MAX_EFFORT),
    ),
    Metric(
        "movements_per_min",
        "1/min",
        "higher",
        "Completed (not brief) movements per minute of episode.",
        f"Kwakkel et al. 2019 (movement count/time); {_SEG}.",
        support=(0.0, None),
    ),
    Metric(
        "sparc",
        "1",
        "higher",
        "Spectral arc length of each completed movement's speed profile (fc 10 Hz, "
        "amplitude threshold 0.05), median; closer to 0 is smoother.",
        "Balasubramanian, Melendez-Calderon, Roby-Brami & Burdet 2015, J NeuroEng Rehabil 12:112.",
        support=(None, 0.0),
    ),
    Metric(
        "speed_peaks",
        "1",
        "lower",
        "Speed peaks per completed movement (local maxima of speed above "
        f"{PEAK_MIN_SHARE:.0%} of the movement's peak; movement units), median.",
        "Rohrer et al. 2002, J Neurosci 22:8297 (movement units).",
        support=(1.0, None),
    ),
    Metric(
        "effort_to_move",
        "effort units",
        "lower",
        "Mean effort of the driving muscle (biceps for flexion, triceps for extension) "
        "over the samples of completed movements.",
        "exotune (device effort, 0..100); design/outcomes.md.",
        support=(0.0, MAX_EFFORT),
    ),
    Metric(
        "onset_latency_s",
        "s",
        "lower",
        "Median time from the driving effort leaving its resting band to movement onset.",
        "Onset detection as in Hodges & Bui 1996 (EMG onset against a resting baseline).",
        support=(0.0, None),
    ),
    Metric(
        "effort_without_motion",
        "share",
        "lower",
        "Share of the episode's samples where a muscle's effort is well above its "
        "resting level while the arm does not move (|speed| <= onset speed, and more "
        f"than {PUSH_MARGIN_S:g} s from any movement).",
        "exotune; design/outcomes.md (the threshold is out of reach).",
        support=(0.0, 1.0),
    ),
    Metric(
        "cocontraction",
        "effort units",
        "lower",
        "Winter's common-area co-contraction index over completed movements: the mean "
        "over their samples of min(E_b, E_t), the activity both muscles share.",
        "Winter 1990, Biomechanics and Motor Control of Human Movement (common area); "
        "Falconer & Winter 1985's ratio 2*sum(min)/sum(E_b+E_t) ranked pairs inversely.",
        support=(0.0, MAX_EFFORT),
    ),
    Metric(
        "unintended_motion",
        "deg/min",
        "lower",
        "Angle travelled per minute while both efforts sit in their resting bands: "
        "motion the person did not drive (brief movements and short reversals are "
        "listed per movement but not added: in validation they were mostly corrections).",
        "exotune; design/outcomes.md.",
        support=(0.0, None),
    ),
    Metric(
        "fighting_share",
        "share",
        "lower",
        "Share of samples annotated 'fighting' (only when the log carries the annotation).",
        "exotune; design/session-data.md (annotated lab logs).",
        per_direction=False,
        support=(0.0, 1.0),
    ),
)
METRIC_NAMES = tuple(m.name for m in METRICS)
_BY_NAME = {m.name: m for m in METRICS}


def metric_registry() -> list[dict[str, Any]]:
    """``[{"name", "unit", "direction", "definition", "reference", "support"}]`` in display
    order (``support``: ``{"lower", "upper"}``, null on an unbounded side)."""
    return [m.as_dict() for m in METRICS]


#: Columns of the per-movement table, in order.
MOVEMENT_COLUMNS = (
    "start_s",
    "end_s",
    "direction",
    "driving_muscle",
    "excursion_deg",
    "peak_speed_deg_s",
    "sparc",
    "speed_peaks",
    "effort",
    "onset_latency_s",
    "brief",
    "reversal",
)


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


def movement_tables(outs: Sequence[EpisodeOutcomes]) -> list[dict[str, list[Any]]]:
    """Each episode's per-movement table, columnar and JSON-ready (``None`` for NaN).

    Episodes of one ``outcomes_many`` batch share its columns: each is converted once.
    """
    converted: dict[int, dict[str, list[Any]]] = {}
    out = []
    for o in outs:
        lists = converted.get(id(o._columns))
        if lists is None:
            lists = {c: _json_list(o._columns[c]) for c in MOVEMENT_COLUMNS}
            converted[id(o._columns)] = lists
        lo, hi = o._rows
        out.append({c: lists[c][lo:hi] for c in MOVEMENT_COLUMNS})
    return out


def movement_arrays(outs: Sequence[EpisodeOutcomes]) -> list[dict[str, Any]]:
    """Each episode's per-movement table as array slices of the batch's columns (text as a
    list, numbers as float64, flags as bool): what a JSON writer with numpy support (the
    backend's ``orjson``) turns into the same text as ``movement_tables`` without a Python
    value per cell (those lists were most of an upload's outcome cost).
    """
    prepared: dict[int, dict[str, Any]] = {}
    out = []
    for o in outs:
        cols = prepared.get(id(o._columns))
        if cols is None:
            cols = {c: _json_array(o._columns[c]) for c in MOVEMENT_COLUMNS}
            prepared[id(o._columns)] = cols
        lo, hi = o._rows
        out.append({c: v[lo:hi] for c, v in cols.items()})
    return out


def _json_array(values: np.ndarray) -> Any:
    """A column in the form a numpy-aware JSON writer writes like ``_json_list``: text as a
    list, numbers as float64."""
    if values.dtype == object:
        return [str(v) for v in values.tolist()]
    if values.dtype == bool:
        return np.ascontiguousarray(values)
    return np.ascontiguousarray(values, dtype=np.float64)


def _py(v: Any) -> Any:
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating | float):
        return float(v) if math.isfinite(v) else None
    return str(v)


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


# --------------------------------------------------------------------------- SPARC


def sparc(
    speed: np.ndarray,
    fs: float,
    fc: float = SPARC_FC_HZ,
    amp_th: float = SPARC_AMP_TH,
    padlevel: int = 4,
) -> float | None:
    """Spectral arc length of one speed profile (Balasubramanian et al. 2015).

    The maths of ``backend.analysis.sparc`` (the whole-episode version it replaces):
    magnitude spectrum of the zero-padded profile normalised to its maximum, kept up
    to ``fc`` and then up to the last frequency whose magnitude reaches ``amp_th``;
    SPARC is minus the arc length of that curve with the frequency axis normalised
    to 0..1.  Closer to 0 is smoother.  ``None`` for fewer than 4 samples or a zero
    profile.
    """
    speed = np.asarray(speed, dtype=float)
    if speed.size < 4 or not np.isfinite(fs) or fs <= 0 or not np.any(speed):
        return None
    nfft = int(2 ** (np.ceil(np.log2(speed.size)) + padlevel))
    mag = np.abs(np.fft.rfft(speed, nfft))
    return _num(float(_sparc_rows(mag[None, :], np.array([fs]), nfft, fc, amp_th)[0]))


def _sparc_rows(mag: np.ndarray, fs: np.ndarray, nfft: int, fc: float, amp_th: float) -> np.ndarray:
    """SPARC of each row of a magnitude-spectrum matrix (rows: profiles, bins 0..nfft/2)."""
    nbin = mag.shape[1]
    peak = mag.max(axis=1)
    ok = mag >= (amp_th * peak)[:, None]
    kmax = np.minimum(np.floor(fc * nfft / fs).astype(np.int64), nbin - 1)  # last bin <= fc
    if kmax.size and kmax.min() < nbin - 1:
        ok &= np.arange(nbin)[None, :] <= kmax[:, None]
    last = nbin - 1 - np.argmax(ok[:, ::-1], axis=1)  # the peak bin is always ok
    width = max(int(last.max()) + 1, 2) if last.size else 2
    with np.errstate(invalid="ignore", divide="ignore"):
        m = mag[:, :width] / peak[:, None]
        df = np.where(last > 0, 1.0 / np.maximum(last, 1), 0.0).astype(m.dtype)
    seg = np.hypot(df[:, None], np.diff(m, axis=1))
    seg[np.arange(width - 1)[None, :] >= last[:, None]] = 0.0
    out = -seg.sum(axis=1, dtype=np.float64)
    return np.where(peak > 0, out, np.nan)


# --------------------------------------------------------------------------- input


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


def _check(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    starts: Any,
    fighting: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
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


# --------------------------------------------------------------------------- helpers


def _group_median(values: np.ndarray, groups: np.ndarray, ngroups: int) -> np.ndarray:
    """Median of ``values`` per group id (NaN values ignored; NaN for an empty group)."""
    ok = np.isfinite(values)
    v, g = values[ok], groups[ok]
    out = np.full(ngroups, np.nan)
    if v.size == 0:
        return out
    order = np.lexsort((v, g))
    v, g = v[order], g[order]
    counts = np.bincount(g, minlength=ngroups)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    has = counts > 0
    lo = first[has] + (counts[has] - 1) // 2
    hi = first[has] + counts[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def _seg_reduce(ufunc: np.ufunc, x: np.ndarray, s: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``ufunc.reduce(x[s_k : e_k + 1])`` per segment k (segments may touch or overlap)."""
    if s.size == 0:
        return np.empty(0, dtype=x.dtype)
    idx = np.empty(2 * s.size, dtype=np.int64)
    idx[0::2] = s
    idx[1::2] = e + 1
    if idx[-1] >= x.shape[0]:
        idx = idx[:-1]
    return ufunc.reduceat(x, idx)[0::2]


def _z(q: float) -> float:
    """Standard normal quantile."""
    return NormalDist().inv_cdf(q)


def _rest_bands(
    effort: np.ndarray, base: np.ndarray, nep: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per episode: (rest level, upper edge of the resting band, "well above rest" level).

    ``base``: ``episode * _EFFORT_LEVELS`` per sample.  See the module doc ("Resting band").
    """
    lvl = effort.astype(np.intp)  # whole units (device efforts are whole numbers)
    np.minimum(lvl, _EFFORT_LEVELS - 1, out=lvl)
    np.maximum(lvl, 0, out=lvl)
    lvl += base
    hist = np.bincount(lvl, minlength=nep * _EFFORT_LEVELS)
    cdf = np.cumsum(hist.reshape(nep, _EFFORT_LEVELS), axis=1)
    total = cdf[:, -1]
    q_hi = np.argmax(cdf >= REST_QUANTILE * total[:, None], axis=1).astype(float)
    q_lo = np.argmax(cdf >= REST_LOW_QUANTILE * total[:, None], axis=1).astype(float)
    zh, zl = _z(REST_QUANTILE), _z(REST_LOW_QUANTILE)
    spread = np.maximum((q_hi - q_lo) / (zh - zl), MIN_REST_SPREAD)
    med = q_hi - zh * spread
    return med, med + REST_BAND_SPREADS * spread, med + WELL_ABOVE_SPREADS * spread


# --------------------------------------------------------------------------- core


@dataclass
class _Batch:
    """Everything computed over the concatenated episodes (internal)."""

    nep: int
    counts: np.ndarray
    duration_min: np.ndarray
    range_deg: np.ndarray
    mv: dict[str, np.ndarray]  # per movement, including "ep" and "dir" (+1/-1)
    per_ep: dict[str, np.ndarray]  # per episode metric arrays (overall / flex / ext)


def _count_at(idx: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    """Number of the (sorted) sample indices ``idx`` in each episode."""
    return np.diff(np.searchsorted(idx, np.append(starts, n)))


def _count_in(mask: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Number of True samples of ``mask`` per episode."""
    return _count_at(np.flatnonzero(mask), starts, mask.shape[0])


def _compute(
    t: np.ndarray,
    a: np.ndarray,
    eb: np.ndarray,
    et: np.ndarray,
    starts: np.ndarray,
    fighting: np.ndarray | None,
) -> _Batch:
    n = t.shape[0]
    nep = starts.shape[0]
    ends = np.append(starts[1:], n)  # exclusive
    counts = ends - starts
    last = ends - 1

    # --- speed: central differences, one-sided at each episode's ends
    v = np.zeros(n)
    if n > 2:
        np.divide(a[2:] - a[:-2], t[2:] - t[:-2], out=v[1:-1])
    multi = counts > 1
    s1, l1 = starts[multi], last[multi]
    v[s1] = (a[s1 + 1] - a[s1]) / (t[s1 + 1] - t[s1])
    v[l1] = (a[l1] - a[l1 - 1]) / (t[l1] - t[l1 - 1])
    v[starts[~multi]] = 0.0
    sp = np.abs(v)
    still = sp <= ONSET_SPEED_DEG_S
    sgn = (v > ONSET_SPEED_DEG_S).view(np.int8) - (v < -ONSET_SPEED_DEG_S).view(np.int8)

    # --- runs of one sign, split at episode starts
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
    ms, me, mdir, mep, mdur = rs[keep], re[keep], rdir[keep], rep[keep], dur[keep]
    nmv = ms.size

    # --- per movement
    # excursion over the samples around the moving ones (the motion starts one sample early)
    xs = np.maximum(ms - 1, starts[mep])
    xe = np.minimum(me + 1, last[mep])
    excursion = _seg_reduce(np.maximum, a, xs, xe) - _seg_reduce(np.minimum, a, xs, xe)
    peak = _seg_reduce(np.maximum, sp, ms, me)
    flex = mdir > 0
    sum_b = _seg_reduce(np.add, eb, ms, me)
    sum_t = _seg_reduce(np.add, et, ms, me)
    sum_min = _seg_reduce(np.add, np.minimum(eb, et), ms, me)
    nsamp = (me - ms + 1).astype(float)
    drive_sum = np.where(flex, sum_b, sum_t)
    effort = drive_sum / nsamp if nmv else np.zeros(0)
    brief = (mdur < BRIEF_S - 1e-9) | (excursion < BRIEF_DEG)
    # short reversals: opposite to the previous movement, soon after it, short
    reversal = np.zeros(nmv, dtype=bool)
    if nmv > 1:
        reversal[1:] = (
            (mep[1:] == mep[:-1])
            & (mdir[1:] != mdir[:-1])
            & (t[ms[1:]] - t[me[:-1]] <= REVERSAL_PAUSE_S + 1e-9)
            & (mdur[1:] < REVERSAL_MAX_S)
            & ~brief[:-1]
        )

    # speed peaks: local maxima of speed inside a movement reaching PEAK_MIN_SHARE of its peak
    peaks = np.ones(nmv)
    if nmv and n > 2:
        mid = sp[1:-1]
        cand = np.flatnonzero((mid > sp[:-2]) & (mid >= sp[2:]) & (sgn[1:-1] != 0)) + 1
        # an episode's first and last samples have no neighbour on one side: never a peak
        # (in a batch the neighbour would be another episode's sample)
        edge = np.zeros(n, dtype=bool)
        edge[starts] = True
        edge[last] = True
        cand = cand[~edge[cand]]
        k = np.searchsorted(ms, cand, side="right") - 1
        ok = k >= 0
        cand, k = cand[ok], k[ok]
        good = (cand <= me[k]) & (sp[cand] >= PEAK_MIN_SHARE * peak[k])
        peaks = np.maximum(np.bincount(k[good], minlength=nmv).astype(float), 1.0)

    # SPARC per movement (batched by FFT length)
    fs_ep = np.where(multi, (counts - 1) / np.maximum(t[last] - t[starts], 1e-12), np.nan)
    sparc_mv = np.full(nmv, np.nan)  # completed movements only (brief ones: NaN)
    length = me - ms + 1
    if nmv:
        expo = np.ceil(np.log2(np.maximum(length, 1))).astype(np.int64) + SPARC_PADLEVEL
        nfft_all = 2**expo
        longest = int(length.max())
        sp32 = np.zeros(n + longest, dtype=np.float32)
        sp32[:n] = sp
        windows = np.lib.stride_tricks.sliding_window_view(sp32, longest)
        for nfft in 2 ** np.flatnonzero(np.bincount(expo)):  # np.unique hashes: slow
            rows = np.flatnonzero((nfft_all == nfft) & (length >= 4) & ~brief)
            for c in range(0, rows.size, 2048):
                r = rows[c : c + 2048]
                width = int(length[r].max())
                prof = windows[ms[r], :width]
                prof = np.where(np.arange(width)[None, :] < length[r, None], prof, 0.0)
                mag = np.abs(np.fft.rfft(prof.astype(np.float32), int(nfft), axis=1))
                sparc_mv[r] = _sparc_rows(mag, fs_ep[mep[r]], int(nfft), SPARC_FC_HZ, SPARC_AMP_TH)

    # resting bands, per episode and muscle
    base = np.repeat(np.arange(nep, dtype=np.intp) * _EFFORT_LEVELS, counts)
    _, rest_b, well_b = _rest_bands(eb, base, nep)
    _, rest_t, well_t = _rest_bands(et, base, nep)
    in_rest_b = eb <= np.repeat(rest_b, counts)
    in_rest_t = et <= np.repeat(rest_t, counts)

    # onset latency: from the last resting sample of the driving effort to movement onset
    latency = np.full(nmv, np.nan)
    if nmv:
        lr = np.empty(nmv, dtype=np.int64)
        for sel, rest in ((flex, in_rest_b), (~flex, in_rest_t)):
            idx_rest = np.flatnonzero(rest)
            pos = np.searchsorted(idx_rest, ms[sel], side="right") - 1
            lr[sel] = np.where(pos >= 0, idx_rest[np.maximum(pos, 0)], -1)
        found = lr >= starts[mep]
        onset_t = t[np.clip(lr + 1, 0, n - 1)]
        # undriven onsets (the driving effort still rests) have no latency
        latency = np.where(found & (lr < ms), np.maximum(t[ms] - onset_t, 0.0), np.nan)

    # --- per sample masks for episode metrics
    # pushing without motion: still, well above rest, and not within PUSH_MARGIN_S of a
    # movement (its slow first and last samples and the onset latency are not "out of reach")
    push_b = np.flatnonzero(still & (eb > np.repeat(well_b, counts)))
    push_t = np.flatnonzero(still & (et > np.repeat(well_t, counts)))
    if nmv and PUSH_MARGIN_S > 0:
        k = np.rint(PUSH_MARGIN_S * np.nan_to_num(fs_ep[mep])).astype(np.int64)
        lo = np.maximum(ms - k, starts[mep])  # sorted: k is constant within an episode
        hi = np.maximum.accumulate(np.minimum(me + k, last[mep]))

        def away(x: np.ndarray) -> np.ndarray:
            j = np.searchsorted(lo, x, side="right") - 1
            return x[(j < 0) | (x > hi[np.maximum(j, 0)])]

        push_b, push_t = away(push_b), away(push_t)
    push_any = np.sort(np.concatenate((push_b, push_t)))
    if push_any.size:
        push_any = push_any[np.append(True, push_any[1:] != push_any[:-1])]
    # unintended: steps i -> i+1 inside an episode while both efforts (at i) rest
    step = np.zeros(n)
    np.subtract(a[1:], a[:-1], out=step[:-1])
    step[last] = 0.0
    u_step = np.where(in_rest_b & in_rest_t, step, 0.0)
    u_all = np.add.reduceat(np.abs(u_step), starts)
    u_flex = 0.5 * (u_all + np.add.reduceat(u_step, starts))  # sum of the positive steps
    u_ext = u_all - u_flex

    duration_min = (t[last] - t[starts]) / 60.0
    range_deg = np.maximum.reduceat(a, starts) - np.minimum.reduceat(a, starts)
    moved = np.maximum.reduceat(sp, starts) > ONSET_SPEED_DEG_S

    per_ep: dict[str, np.ndarray] = {}
    comp = ~brief
    with np.errstate(invalid="ignore", divide="ignore"):
        for key, sel in (("", comp), ("flexion", comp & flex), ("extension", comp & ~flex)):
            g = mep[sel]
            per_ep[f"rom_deg{key}"] = _group_median(excursion[sel], g, nep)
            per_ep[f"sparc{key}"] = _group_median(sparc_mv[sel], g, nep)
            per_ep[f"speed_peaks{key}"] = _group_median(peaks[sel], g, nep)
            per_ep[f"onset_latency_s{key}"] = _group_median(latency[sel], g, nep)
            cnt = np.bincount(g, minlength=nep).astype(float)
            travelled = np.bincount(g, weights=excursion[sel], minlength=nep)
            per_ep[f"excursion_per_min{key}"] = np.where(
                moved & (duration_min > 0),
                travelled / np.where(duration_min > 0, duration_min, 1.0),
                np.nan,
            )
            per_ep[f"movements_per_min{key}"] = np.where(
                moved & (duration_min > 0),
                cnt / np.where(duration_min > 0, duration_min, 1.0),
                np.nan,
            )
            ns = np.bincount(g, weights=nsamp[sel], minlength=nep)
            ds = np.bincount(g, weights=drive_sum[sel], minlength=nep)
            per_ep[f"effort_to_move{key}"] = np.where(ns > 0, ds / ns, np.nan)
            mins = np.bincount(g, weights=sum_min[sel], minlength=nep)
            # Winter's common area per sample: mean of min(E_b, E_t) over movement samples
            per_ep[f"cocontraction{key}"] = np.where(ns > 0, mins / ns, np.nan)
        cnt_all = counts.astype(float)
        pb = _count_at(push_b, starts, n)
        pt = _count_at(push_t, starts, n)
        pboth = _count_at(push_any, starts, n)
        per_ep["effort_without_motion"] = np.where(multi, pboth / cnt_all, np.nan)
        per_ep["effort_without_motionflexion"] = np.where(multi, pb / cnt_all, np.nan)
        per_ep["effort_without_motionextension"] = np.where(multi, pt / cnt_all, np.nan)
        dm = np.where(duration_min > 0, duration_min, np.nan)
        per_ep["unintended_motion"] = u_all / dm
        per_ep["unintended_motionflexion"] = u_flex / dm
        per_ep["unintended_motionextension"] = u_ext / dm
        if fighting is not None:
            share = _count_in(fighting, starts) / cnt_all
            per_ep["fighting_share"] = np.where(multi, share, np.nan)
        else:
            per_ep["fighting_share"] = np.full(nep, np.nan)
        per_ep["range_deg"] = np.where(multi, range_deg, np.nan)
        # effort spent and angle travelled, over whole episodes (reduceat over episode starts)
        path = np.zeros(n)
        if n > 1:
            path[1:] = np.abs(np.diff(a))
        path[starts] = 0.0
        per_ep["path_per_min"] = np.add.reduceat(path, starts) / dm
        per_ep["effort_mean"] = np.where(multi, np.add.reduceat(eb + et, starts) / counts, np.nan)

    mv = {
        "ep": mep,
        "dir": mdir,
        "start_s": t[ms],
        "end_s": t[me],
        "excursion_deg": excursion,
        "peak_speed_deg_s": peak,
        "sparc": sparc_mv,
        "speed_peaks": peaks,
        "effort": effort,
        "onset_latency_s": latency,
        "brief": brief,
        "reversal": reversal,
    }
    return _Batch(nep, counts, duration_min, range_deg, mv, per_ep)


def _direction_names(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    flex = d > 0
    return (
        np.where(flex, "flexion", "extension").astype(object),
        np.where(flex, "biceps", "triceps").astype(object),
    )


def outcomes_many(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    starts: Any,
    fighting: Any = None,
) -> list[EpisodeOutcomes]:
    """Outcomes of many episodes stored end to end in the same four arrays.

    ``starts``: the index of each episode's first sample (``[0, n_0, n_0 + n_1, ...]``).
    ``fighting``: optional boolean array (same length) of the ``fighting`` annotation.
    Raises ``ValueError`` naming the array for non-finite values, unequal lengths,
    time not strictly increasing within an episode, or bad ``starts``.
    """
    t, a, eb, et, st, f = _check(time_s, angle_deg, biceps_effort, triceps_effort, starts, fighting)
    if t.shape[0] == 0:
        return []
    b = _compute(t, a, eb, et, st, f)
    mv = b.mv
    dirs, muscles = _direction_names(mv["dir"])
    bounds = np.searchsorted(mv["ep"], np.arange(b.nep + 1))
    cols = {c: mv[c] for c in MOVEMENT_COLUMNS if c in mv}
    cols["direction"] = dirs
    cols["driving_muscle"] = muscles
    per_dir = [m.name for m in METRICS if m.per_direction]
    rows = {
        "": _rows(b.per_ep, METRIC_NAMES, ""),
        "flexion": _rows(b.per_ep, per_dir, "flexion"),
        "extension": _rows(b.per_ep, per_dir, "extension"),
    }
    bl = bounds.tolist()
    out = []
    for j, (m0, f0, e0) in enumerate(
        zip(rows[""], rows["flexion"], rows["extension"], strict=True)
    ):
        out.append(EpisodeOutcomes(m0, f0, e0, cols, (bl[j], bl[j + 1])))
    return out


def _rows(per_ep: dict[str, np.ndarray], names: Sequence[str], suffix: str) -> list[dict]:
    """Per episode ``{name: float | None}`` from per-metric arrays (NaN -> None)."""
    columns = []
    for name in names:
        v = per_ep[name + suffix]
        col = v.astype(object)
        col[~np.isfinite(v)] = None
        columns.append(col.tolist())
    return [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]


def episode_outcomes(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    fighting: Any = None,
) -> EpisodeOutcomes:
    """Outcomes of one episode (see the module doc for every definition)."""
    n = np.asarray(time_s).reshape(-1).shape[0]
    if n == 0:
        raise ValueError("time_s is empty: an episode needs at least one sample")
    return outcomes_many(time_s, angle_deg, biceps_effort, triceps_effort, [0], fighting)[0]


def segment_movements(
    time_s: Any, angle_deg: Any, biceps_effort: Any, triceps_effort: Any
) -> dict[str, np.ndarray]:
    """The per-movement table of one episode (columns ``MOVEMENT_COLUMNS``)."""
    return episode_outcomes(time_s, angle_deg, biceps_effort, triceps_effort).movements


# --------------------------------------------------------------------------- per pair

# Two-sided 97.5% quantiles of Student's t for 1..30 degrees of freedom.
_T975 = (
    12.706204736,
    4.302652730,
    3.182446305,
    2.776445105,
    2.570581836,
    2.446911851,
    2.364624252,
    2.306004135,
    2.262157163,
    2.228138852,
    2.200985160,
    2.178812830,
    2.160368656,
    2.144786688,
    2.131449546,
    2.119905299,
    2.109815578,
    2.100922040,
    2.093024054,
    2.085963447,
    2.079613845,
    2.073873068,
    2.068657610,
    2.063898562,
    2.059538553,
    2.055529439,
    2.051830516,
    2.048407142,
    2.045229642,
    2.042272456,
)


def t975(df: int) -> float:
    """97.5% quantile of Student's t with ``df`` degrees of freedom (exact table to 30,
    then the Cornish-Fisher expansion, error < 1e-5)."""
    if df < 1:
        raise ValueError("df must be >= 1")
    if df <= 30:
        return _T975[df - 1]
    z = 1.959963984540054
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


def within_support(
    mean: np.ndarray, half: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(ci_low, ci_high)``: the t-interval ``mean +- half`` intersected with the support
    ``[lower, upper]`` (``-inf`` / ``inf`` on an unbounded side), elementwise.

    The mean of values inside the support lies inside it, so the intersection holds the
    mean and keeps the interval's coverage; the support is widened to the mean should the
    values stray outside it (rounding, data from outside the device), so that the mean is
    always inside its interval and never changed.
    """
    low = np.maximum(mean - half, np.minimum(lower, mean))
    high = np.minimum(mean + half, np.maximum(upper, mean))
    return low, high


def _support_arrays(supports: Sequence[Support]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds as float arrays, ``-inf`` / ``inf`` for None."""
    lower = np.array([-math.inf if lo is None else lo for lo, _ in supports], dtype=float)
    upper = np.array([math.inf if hi is None else hi for _, hi in supports], dtype=float)
    return lower, upper


def interval(
    values: Sequence[float | None], support: Support = (None, None)
) -> dict[str, float | None]:
    """``{"mean", "ci_low", "ci_high"}`` over the values that are not None.

    The interval is the 95% Student t-interval for the mean across episodes,
    ``mean +- t_{0.975, n-1} * sd / sqrt(n)`` (``sd`` with ``n - 1``), intersected with
    ``support`` (``(lower, upper)``, None: unbounded; a metric's ``Metric.support``), see
    ``within_support``; ``ci_low`` and ``ci_high`` are None with fewer than two values,
    everything None with none.  The mean is the plain mean whatever the support.
    """
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"mean": None, "ci_low": None, "ci_high": None}
    n = len(vals)
    mean = math.fsum(vals) / n
    if n < 2:
        return {"mean": mean, "ci_low": None, "ci_high": None}
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (n - 1))
    half = t975(n - 1) * sd / math.sqrt(n)
    lower, upper = _support_arrays([support])
    low, high = within_support(np.array([mean]), np.array([half]), lower, upper)
    return {"mean": mean, "ci_low": float(low[0]), "ci_high": float(high[0])}


def _intervals(
    x: np.ndarray, supports: Sequence[Support] | None = None
) -> list[dict[str, float | None]]:
    """``interval`` of each column of ``x`` (episodes x quantities, NaN: no value) with the
    column's support (``supports``, one per column; None: all unbounded), vectorised: the
    same t-interval, summed by numpy instead of ``math.fsum`` (equal to ~1e-15)."""
    ok = np.isfinite(x)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(ok, x, 0.0).sum(axis=0) / n
        dev = np.where(ok, x - mean, 0.0)
        sd = np.sqrt((dev * dev).sum(axis=0) / (n - 1))
    tq = np.array([t975(int(k) - 1) if k >= 2 else np.nan for k in n.tolist()])
    half = tq * sd / np.sqrt(np.maximum(n, 1))
    lower, upper = _support_arrays(supports or [(None, None)] * x.shape[1])
    with np.errstate(invalid="ignore"):
        low, high = within_support(mean, half, lower, upper)
    out: list[dict[str, float | None]] = []
    for k, m, lo, hi in zip(n.tolist(), mean.tolist(), low.tolist(), high.tolist(), strict=True):
        if k == 0:
            out.append({"mean": None, "ci_low": None, "ci_high": None})
        elif k < 2:
            out.append({"mean": m, "ci_low": None, "ci_high": None})
        else:
            out.append({"mean": m, "ci_low": lo, "ci_high": hi})
    return out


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
    (``flexion`` / ``extension`` for metrics reported per direction); see ``interval``
    (computed for all metrics at once, the same formula).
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


def resting_bands(
    effort: np.ndarray, starts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: (inside its episode's resting band, well above its episode's rest level).

    ``effort`` holds one muscle's samples of episodes stored end to end
    (``starts``: each episode's first index; None for one episode).  The same
    resting band as the metrics above (module doc, "Resting band"), for callers
    that need it per sample (the clinical reward of ``models.rewards``).
    """
    e = np.asarray(effort, dtype=np.float64).reshape(-1)
    st = np.zeros(1, dtype=np.intp) if starts is None else np.asarray(starts, dtype=np.intp)
    if e.size == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    counts = np.diff(np.append(st, e.size))
    base = np.repeat(np.arange(st.size, dtype=np.intp) * _EFFORT_LEVELS, counts)
    _, rest, well = _rest_bands(e, base, st.size)
    return e <= np.repeat(rest, counts), e > np.repeat(well, counts)
