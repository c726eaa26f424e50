"""Range checks, segmentation into episodes, and warnings (all vectorised)."""

from __future__ import annotations

import numpy as np

from backend.ingest.columns import Table
from backend.ingest.problems import Problems
from backend.ingest.types import UploadMeta
from models.episode import ANGLE_RANGE, ANGLE_SLACK, EFFORT_RANGE, Episode

THRESHOLD_RANGE = (0.0, 100.0)
GAIN_RANGE = (0.2, 20.0)
MAX_GAP_S = 1.0  # a longer gap between samples starts a new episode
NOMINAL_RATE_HZ = 20.0
RATE_FACTOR = 2.0  # warn when an episode's rate is outside [20/2, 20*2] Hz
SATURATED = 100.0


def _fmt(v: float) -> str:
    return f"{v:g}"


def check_ranges(t: Table, problems: Problems) -> None:
    lo_a, hi_a = ANGLE_RANGE[0] - ANGLE_SLACK, ANGLE_RANGE[1] + ANGLE_SLACK
    checks = [
        (
            "angle_deg",
            lo_a,
            hi_a,
            f"outside {_fmt(ANGLE_RANGE[0])}-{_fmt(ANGLE_RANGE[1])} degrees "
            f"(with {_fmt(ANGLE_SLACK)} degrees of slack)",
        ),
        ("biceps_effort", *EFFORT_RANGE, "outside 0-100"),
        ("triceps_effort", *EFFORT_RANGE, "outside 0-100"),
        ("biceps_threshold", *THRESHOLD_RANGE, "outside 0-100"),
        ("triceps_threshold", *THRESHOLD_RANGE, "outside 0-100"),
    ]
    for f, lo, hi, what in checks:
        v = t.cols.get(f)
        if v is None or v.shape[0] == 0:
            continue
        if v.min() >= lo and v.max() <= hi:  # quick screen; NaN falls through to the mask
            continue
        _out_of_range(t, problems, f, (v < lo) | (v > hi), what)
    for f in ("biceps_gain", "triceps_gain"):
        v = t.cols.get(f)
        if v is not None:
            _out_of_range(t, problems, f, v <= 0, "not positive (a gain must be positive)")


def _out_of_range(t: Table, problems: Problems, f: str, bad: np.ndarray, what: str) -> None:
    """An ``out_of_range`` problem for each row of column ``f`` where ``bad`` holds."""
    name = t.colnames.get(f, f)
    problems.add_where(
        "out_of_range",
        bad,
        t.rows,
        name,
        lambda v, r: f"Row {r}, {name}: {_fmt(float(v))} is {what}.",
        t.cols[f],
    )


def _changes(v: np.ndarray) -> np.ndarray:
    """Where v[i+1] differs from v[i]; NaN equals NaN."""
    a, b = v[1:], v[:-1]
    if v.dtype.kind == "f":
        return (a != b) & ~(np.isnan(a) & np.isnan(b))
    return a != b


_STEP_BLOCK = 1 << 17


def _time_steps(time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step ``time[i+1] - time[i]``: (a gap over ``MAX_GAP_S``, going back, not moving),
    computed a block at a time: no float64 array of the steps the size of the file (an
    upload's memory peak, docs/benchmarks.md)."""
    m = max(time.shape[0] - 1, 0)
    gap, back, still = (np.empty(m, dtype=bool) for _ in range(3))
    for s in range(0, m, _STEP_BLOCK):
        e = min(s + _STEP_BLOCK, m)
        d = time[s + 1 : e + 1] - time[s:e]
        np.greater(d, MAX_GAP_S, out=gap[s:e])
        np.less(d, 0.0, out=back[s:e])
        np.equal(d, 0.0, out=still[s:e])
    return gap, back, still


def segment(t: Table, problems: Problems) -> tuple[np.ndarray, np.ndarray]:
    """Episode [start, end) row indices; reports time not increasing."""
    time = t.cols["time_s"]
    n = time.shape[0]
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    brk, back, still = _time_steps(time)
    brk |= _changes(t.cols["biceps_threshold"])
    brk |= _changes(t.cols["triceps_threshold"])
    for f in ("biceps_gain", "triceps_gain"):
        if f in t.cols:
            brk |= _changes(t.cols[f])
    if t.task_codes is not None:
        brk |= _changes(t.task_codes)
    if t.episode_codes is not None:
        brk |= _changes(t.episode_codes)
    else:
        brk |= back  # time going back starts a new recording
    stuck = ~brk & (back | still)
    if stuck.any():
        idx = np.flatnonzero(stuck) + 1
        prev_rows = t.rows[idx - 1]
        vals, prev = time[idx], time[idx - 1]
        name = t.colnames.get("time_s", "time_s")
        problems.add_rows(
            "time_not_increasing",
            t.rows[idx],
            name,
            lambda k, r: (
                f"Row {r}, {name}: time {_fmt(vals[k])} does not increase after "
                f"{_fmt(prev[k])} (row {prev_rows[k]}) within the same episode."
            ),
        )
    starts = np.concatenate(([0], np.flatnonzero(brk) + 1)).astype(np.int64)
    ends = np.concatenate((starts[1:], [n])).astype(np.int64)
    return starts, ends


def build_episodes(
    t: Table, starts: np.ndarray, ends: np.ndarray, meta: UploadMeta, warnings: Problems
) -> list[Episode]:
    c = t.cols
    time, angle = c["time_s"], c["angle_deg"]
    bi, tri = c["biceps_effort"], c["triceps_effort"]
    thb, tht = c["biceps_threshold"], c["triceps_threshold"]
    gb, gt = c.get("biceps_gain"), c.get("triceps_gain")
    # sampling rate, before the times are rebased below: a vectorised mean-rate screen,
    # then the median step for the suspects
    lo_rate, hi_rate = NOMINAL_RATE_HZ / RATE_FACTOR, NOMINAL_RATE_HZ * RATE_FACTOR
    cnt = ends - starts
    dur = time[ends - 1] - time[starts]
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_rate = np.where(dur > 0, (cnt - 1) / dur, np.inf)
    suspects = np.flatnonzero((cnt >= 2) & ~((mean_rate >= lo_rate) & (mean_rate <= hi_rate)))
    rate_off: list[tuple[int, float]] = []
    for k in suspects.tolist():
        s, e = int(starts[k]), int(ends[k])
        med = float(np.median(np.diff(time[s:e])))
        rate = 1.0 / med if med > 0 else float("inf")
        if not lo_rate <= rate <= hi_rate:
            rate_off.append((k, rate))

    if not time.flags.writeable:  # a parsed frame's column (pandas' copy-on-write)
        time = time.copy()
    episodes: list[Episode] = []
    short: list[int] = []
    for k, (s, e) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        if t.task_codes is not None:
            task = t.task_labels[int(t.task_codes[s])]
        else:
            task = (meta.task or "").strip()
        g_b = None if gb is None or np.isnan(gb[s]) else float(gb[s])
        g_t = None if gt is None or np.isnan(gt[s]) else float(gt[s])
        # each episode's times from 0, in place: the table's time column is not used after
        ts = time[s:e]
        np.subtract(ts, ts[0], out=ts)
        ep = Episode(
            index=k,
            task=task,
            biceps_threshold=float(thb[s]),
            triceps_threshold=float(tht[s]),
            time_s=ts,
            angle_deg=angle[s:e],
            biceps_effort=bi[s:e],
            triceps_effort=tri[s:e],
            biceps_gain=g_b,
            triceps_gain=g_t,
            first_row=int(t.rows[s]),
            channels={f: v[s:e] for f, v in t.channels.items()},
            checked=True,  # float64 columns of one length, every series value checked
        )
        if float(ts[-1]) < meta.min_episode_s:
            ep.flags.append("short")
            short.append(k)
        episodes.append(ep)

    for k, _rate in rate_off:
        episodes[k].flags.append("sampling_rate")

    _rate_warnings(episodes, rate_off, warnings)
    for k in short:
        ep = episodes[k]
        warnings.add(
            "short_episode",
            f"Episode {k + 1} (from row {ep.first_row}, thresholds {_fmt(ep.biceps_threshold)}/"
            f"{_fmt(ep.triceps_threshold)}) lasts {ep.duration_s:.2f} s, less than "
            f"{_fmt(meta.min_episode_s)} s: it is kept but left out of training.",
            ep.first_row,
        )
    _saturation_warnings(t, warnings)
    _gain_warnings(episodes, t, warnings)
    return episodes


def _rate_warnings(
    episodes: list[Episode], off: list[tuple[int, float]], warnings: Problems
) -> None:
    if not off:
        return
    if len(off) == len(episodes) and len(episodes) > 1:
        rates = np.array([r for _, r in off])
        warnings.add(
            "sampling_rate",
            f"The sampling rate ({_fmt(round(float(np.median(rates)), 1))} Hz, median over episodes) "
            f"is far from the device's {_fmt(NOMINAL_RATE_HZ)} Hz: check the time column's unit "
            "(seconds are expected).",
            episodes[0].first_row,
        )
        return
    for k, rate in off:
        ep = episodes[k]
        warnings.add(
            "sampling_rate",
            f"Episode {k + 1} (from row {ep.first_row}) is sampled at {_fmt(round(rate, 1))} Hz, far "
            f"from the device's {_fmt(NOMINAL_RATE_HZ)} Hz: check the time column's unit "
            "(seconds are expected).",
            ep.first_row,
        )


def _saturation_warnings(t: Table, warnings: Problems) -> None:
    n = t.rows.shape[0]
    for f in ("biceps_effort", "triceps_effort"):
        sat = t.cols[f] >= SATURATED
        cnt = int(np.count_nonzero(sat))
        if cnt:
            first = int(t.rows[int(np.argmax(sat))])
            name = t.colnames.get(f, f)
            warnings.add(
                "saturated",
                f"{name} is saturated (at {_fmt(SATURATED)}) in {cnt} of {n} rows "
                f"({100.0 * cnt / n:.1f}%), first at row {first}: consider a lower gain.",
                first,
                name,
            )


def _gain_warnings(episodes: list[Episode], t: Table, warnings: Problems) -> None:
    pairs = {
        (e.biceps_gain, e.triceps_gain)
        for e in episodes
        if e.biceps_gain is not None or e.triceps_gain is not None
    }
    if len(pairs) > 1:
        shown = ", ".join(
            f"{'?' if b is None else _fmt(b)}/{'?' if tr is None else _fmt(tr)}"
            for b, tr in sorted(pairs, key=lambda p: (p[0] or 0.0, p[1] or 0.0))[:10]
        )
        warnings.add(
            "gains_differ",
            f"The episodes were recorded at different gains (biceps/triceps: {shown}); "
            "they are kept apart and never pooled silently.",
        )
    for f in ("biceps_gain", "triceps_gain"):
        v = t.cols.get(f)
        if v is None:
            continue
        odd = (v < GAIN_RANGE[0]) | (v > GAIN_RANGE[1])
        if odd.any():
            first = int(t.rows[int(np.argmax(odd))])
            warnings.add(
                "gain_out_of_range",
                f"{t.colnames.get(f, f)} has values outside the device's {_fmt(GAIN_RANGE[0])}-"
                f"{_fmt(GAIN_RANGE[1])} range (first at row {first}).",
                first,
                t.colnames.get(f, f),
            )
