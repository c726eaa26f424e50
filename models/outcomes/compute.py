"""The outcome metrics of many episodes at once (the definitions: package doc).

``outcomes_many`` checks the input, then ``_compute`` runs the named steps over the
episodes stored end to end: segmentation (``models.outcomes.segmentation``), each
movement's features, speed peaks and SPARC, the resting bands, onset latency,
effort without motion, unintended motion, and the per-episode metrics (overall,
flexion, extension).  All vectorised over the batch (the upload path).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.outcomes.registry import (
    BRIEF_DEG,
    BRIEF_S,
    METRIC_NAMES,
    METRICS,
    MOVEMENT_COLUMNS,
    ONSET_SPEED_DEG_S,
    PEAK_MIN_SHARE,
    PUSH_MARGIN_S,
    REVERSAL_MAX_S,
    REVERSAL_PAUSE_S,
    SPARC_AMP_TH,
    SPARC_FC_HZ,
    SPARC_PADLEVEL,
)
from models.outcomes.rest import episode_base, low_drive_cut, rest_levels, undriven_steps
from models.outcomes.segmentation import (
    Layout,
    Movements,
    angular_speed,
    check_input,
    check_pressure,
    direction_signs,
    movements,
    seg_reduce,
)
from models.outcomes.serialise import EpisodeOutcomes
from models.outcomes.sparc import sparc_rows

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


def _count_at(idx: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    """Number of the (sorted) sample indices ``idx`` in each episode."""
    return np.diff(np.searchsorted(idx, np.append(starts, n)))


def _count_in(mask: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Number of True samples of ``mask`` per episode."""
    return _count_at(np.flatnonzero(mask), starts, mask.shape[0])


# --------------------------------------------------------------------------- steps


@dataclass
class _Features:
    """Per movement: what the metrics aggregate."""

    excursion: np.ndarray
    peak: np.ndarray  # peak speed
    flex: np.ndarray  # flexion (biceps drives)
    nsamp: np.ndarray  # moving samples (float)
    drive_sum: np.ndarray  # sum of the driving effort over them
    sum_min: np.ndarray  # sum of min(E_b, E_t) over them
    effort: np.ndarray  # mean driving effort
    brief: np.ndarray
    reversal: np.ndarray


def _movement_features(
    t: np.ndarray, a: np.ndarray, eb: np.ndarray, et: np.ndarray, sp: np.ndarray,
    lay: Layout, mv: Movements,
) -> _Features:  # fmt: skip
    """Excursion, peak speed, driving effort, co-contraction sums, brief and reversal flags."""
    ms, me, mdir, mep, mdur, nmv = mv.start, mv.end, mv.direction, mv.episode, mv.duration, mv.count
    # excursion over the samples around the moving ones (the motion starts one sample early)
    xs = np.maximum(ms - 1, lay.starts[mep])
    xe = np.minimum(me + 1, lay.last[mep])
    excursion = seg_reduce(np.maximum, a, xs, xe) - seg_reduce(np.minimum, a, xs, xe)
    peak = seg_reduce(np.maximum, sp, ms, me)
    flex = mdir > 0
    sum_b = seg_reduce(np.add, eb, ms, me)
    sum_t = seg_reduce(np.add, et, ms, me)
    sum_min = seg_reduce(np.add, np.minimum(eb, et), ms, me)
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
    return _Features(excursion, peak, flex, nsamp, drive_sum, sum_min, effort, brief, reversal)


def _speed_peaks(
    sp: np.ndarray, sgn: np.ndarray, lay: Layout, mv: Movements, peak: np.ndarray
) -> np.ndarray:
    """Local maxima of speed inside each movement reaching ``PEAK_MIN_SHARE`` of its peak (>= 1)."""
    n, nmv = lay.n, mv.count
    peaks = np.ones(nmv)
    if nmv and n > 2:
        mid = sp[1:-1]
        cand = np.flatnonzero((mid > sp[:-2]) & (mid >= sp[2:]) & (sgn[1:-1] != 0)) + 1
        # an episode's first and last samples have no neighbour on one side: never a peak
        # (in a batch the neighbour would be another episode's sample)
        edge = np.zeros(n, dtype=bool)
        edge[lay.starts] = True
        edge[lay.last] = True
        cand = cand[~edge[cand]]
        k = np.searchsorted(mv.start, cand, side="right") - 1
        ok = k >= 0
        cand, k = cand[ok], k[ok]
        good = (cand <= mv.end[k]) & (sp[cand] >= PEAK_MIN_SHARE * peak[k])
        peaks = np.maximum(np.bincount(k[good], minlength=nmv).astype(float), 1.0)
    return peaks


def _sampling_rates(t: np.ndarray, lay: Layout) -> np.ndarray:
    """Each episode's mean sampling rate (Hz), NaN for a one-sample episode."""
    return np.where(
        lay.multi,
        (lay.counts - 1) / np.maximum(t[lay.last] - t[lay.starts], 1e-12),
        np.nan,
    )


def _movement_sparc(
    sp: np.ndarray, fs_ep: np.ndarray, lay: Layout, mv: Movements, brief: np.ndarray
) -> np.ndarray:
    """SPARC of each completed movement's speed profile (brief ones: NaN), batched by FFT length."""
    ms, me, nmv = mv.start, mv.end, mv.count
    sparc_mv = np.full(nmv, np.nan)
    length = me - ms + 1
    if nmv:
        expo = np.ceil(np.log2(np.maximum(length, 1))).astype(np.int64) + SPARC_PADLEVEL
        nfft_all = 2**expo
        longest = int(length.max())
        sp32 = np.zeros(lay.n + longest, dtype=np.float32)
        sp32[: lay.n] = sp
        windows = np.lib.stride_tricks.sliding_window_view(sp32, longest)
        for nfft in 2 ** np.flatnonzero(np.bincount(expo)):  # np.unique hashes: slow
            rows = np.flatnonzero((nfft_all == nfft) & (length >= 4) & ~brief)
            for c in range(0, rows.size, 2048):
                r = rows[c : c + 2048]
                width = int(length[r].max())
                prof = windows[ms[r], :width]
                prof = np.where(np.arange(width)[None, :] < length[r, None], prof, 0.0)
                mag = np.abs(np.fft.rfft(prof.astype(np.float32), int(nfft), axis=1))
                sparc_mv[r] = sparc_rows(
                    mag, fs_ep[mv.episode[r]], int(nfft), SPARC_FC_HZ, SPARC_AMP_TH
                )
    return sparc_mv


@dataclass
class _Rest:
    """Per sample: each muscle inside its resting band; per episode: its "well above" level."""

    in_b: np.ndarray
    in_t: np.ndarray
    well_b: np.ndarray
    well_t: np.ndarray


def _resting(eb: np.ndarray, et: np.ndarray, lay: Layout) -> _Rest:
    base = episode_base(lay.counts)
    _, rest_b, well_b = rest_levels(eb, base, lay.nep)
    _, rest_t, well_t = rest_levels(et, base, lay.nep)
    return _Rest(
        eb <= np.repeat(rest_b, lay.counts), et <= np.repeat(rest_t, lay.counts), well_b, well_t
    )


def _onset_latency(
    t: np.ndarray, lay: Layout, mv: Movements, flex: np.ndarray, rest: _Rest
) -> np.ndarray:
    """From the last resting sample of the driving effort to movement onset (NaN: undriven)."""
    ms, nmv, n = mv.start, mv.count, lay.n
    latency = np.full(nmv, np.nan)
    if nmv:
        lr = np.empty(nmv, dtype=np.int64)
        for sel, in_rest in ((flex, rest.in_b), (~flex, rest.in_t)):
            idx_rest = np.flatnonzero(in_rest)
            pos = np.searchsorted(idx_rest, ms[sel], side="right") - 1
            lr[sel] = np.where(pos >= 0, idx_rest[np.maximum(pos, 0)], -1)
        found = lr >= lay.starts[mv.episode]
        onset_t = t[np.clip(lr + 1, 0, n - 1)]
        # undriven onsets (the driving effort still rests) have no latency
        latency = np.where(found & (lr < ms), np.maximum(t[ms] - onset_t, 0.0), np.nan)
    return latency


def _pushing(
    eb: np.ndarray, et: np.ndarray, still: np.ndarray, rest: _Rest, lay: Layout,
    mv: Movements, fs_ep: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Samples pushing without motion (biceps, triceps, either; sorted indices): still, well
    above rest, and not within ``PUSH_MARGIN_S`` of a movement (its slow first and last
    samples and the onset latency are not "out of reach")."""
    counts = lay.counts
    push_b = np.flatnonzero(still & (eb > np.repeat(rest.well_b, counts)))
    push_t = np.flatnonzero(still & (et > np.repeat(rest.well_t, counts)))
    if mv.count and PUSH_MARGIN_S > 0:
        mep = mv.episode
        k = np.rint(PUSH_MARGIN_S * np.nan_to_num(fs_ep[mep])).astype(np.int64)
        lo = np.maximum(mv.start - k, lay.starts[mep])  # sorted: k is constant within an episode
        hi = np.maximum.accumulate(np.minimum(mv.end + k, lay.last[mep]))

        def away(x: np.ndarray) -> np.ndarray:
            j = np.searchsorted(lo, x, side="right") - 1
            return x[(j < 0) | (x > hi[np.maximum(j, 0)])]

        push_b, push_t = away(push_b), away(push_t)
    push_any = np.sort(np.concatenate((push_b, push_t)))
    if push_any.size:
        push_any = push_any[np.append(True, push_any[1:] != push_any[:-1])]
    return push_b, push_t, push_any


def _unintended(
    a: np.ndarray, rest: _Rest, lay: Layout
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle travelled per episode (all, flexion, extension) over steps i -> i+1 inside an
    episode while both efforts (at i) rest."""
    step = np.zeros(lay.n)
    np.subtract(a[1:], a[:-1], out=step[:-1])
    step[lay.last] = 0.0
    u_step = np.where(rest.in_b & rest.in_t, step, 0.0)
    u_all = np.add.reduceat(np.abs(u_step), lay.starts)
    u_flex = 0.5 * (u_all + np.add.reduceat(u_step, lay.starts))  # sum of the positive steps
    return u_all, u_flex, u_all - u_flex


def _low_drive(
    a: np.ndarray, eb: np.ndarray, et: np.ndarray, lay: Layout
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle travelled per episode (all, flexion, extension) over steps i -> i+1 inside an
    episode while the muscle driving the step's direction (at i) is below
    ``LOW_DRIVE_SHARE`` of its own range (``LOW_DRIVE_RANGE`` quantiles of the episode)."""
    base = episode_base(lay.counts)
    step = np.zeros(lay.n)
    np.subtract(a[1:], a[:-1], out=step[:-1])
    step[lay.last] = 0.0
    low = [e < np.repeat(low_drive_cut(e, base, lay.nep), lay.counts) for e in (eb, et)]
    flexing, extending = undriven_steps(step, *low)
    flex = np.where(flexing, step, 0.0)
    ext = np.where(extending, -step, 0.0)
    u_flex = np.add.reduceat(flex, lay.starts)
    u_ext = np.add.reduceat(ext, lay.starts)
    return u_flex + u_ext, u_flex, u_ext


def _interaction_force(pressure: np.ndarray | None, lay: Layout) -> np.ndarray:
    """Per episode: mean over samples of |daq_0 - median| + |daq_1 - median| (the medians
    the episode's own; NaN readings left out; NaN without pressure channels)."""
    if pressure is None:
        return np.full(lay.nep, np.nan)
    ep = np.repeat(np.arange(lay.nep), lay.counts)
    total = np.zeros(lay.nep)
    for ch in pressure:
        med = np.repeat(_group_median(ch, ep, lay.nep), lay.counts)
        dev = np.abs(ch - med)
        ok = np.isfinite(dev)
        n_ok = np.bincount(ep[ok], minlength=lay.nep).astype(float)
        total += np.bincount(ep[ok], weights=dev[ok], minlength=lay.nep) / np.where(
            n_ok > 0, n_ok, np.nan
        )
    return total


def _movement_metrics(
    per_ep: dict[str, np.ndarray], f: _Features, mv: Movements, sparc_mv: np.ndarray,
    peaks: np.ndarray, latency: np.ndarray, moved: np.ndarray, duration_min: np.ndarray,
    nep: int,
) -> None:  # fmt: skip
    """The metrics over completed movements, overall and per direction, into ``per_ep``."""
    comp = ~f.brief
    for key, sel in (("", comp), ("flexion", comp & f.flex), ("extension", comp & ~f.flex)):
        g = mv.episode[sel]
        per_ep[f"rom_deg{key}"] = _group_median(f.excursion[sel], g, nep)
        per_ep[f"sparc{key}"] = _group_median(sparc_mv[sel], g, nep)
        per_ep[f"speed_peaks{key}"] = _group_median(peaks[sel], g, nep)
        per_ep[f"onset_latency_s{key}"] = _group_median(latency[sel], g, nep)
        cnt = np.bincount(g, minlength=nep).astype(float)
        travelled = np.bincount(g, weights=f.excursion[sel], minlength=nep)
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
        ns = np.bincount(g, weights=f.nsamp[sel], minlength=nep)
        ds = np.bincount(g, weights=f.drive_sum[sel], minlength=nep)
        per_ep[f"effort_to_move{key}"] = np.where(ns > 0, ds / ns, np.nan)
        mins = np.bincount(g, weights=f.sum_min[sel], minlength=nep)
        # Winter's common area per sample: mean of min(E_b, E_t) over movement samples
        per_ep[f"cocontraction{key}"] = np.where(ns > 0, mins / ns, np.nan)


def _sample_metrics(
    per_ep: dict[str, np.ndarray], a: np.ndarray, eb: np.ndarray, et: np.ndarray,
    lay: Layout, pushing: tuple[np.ndarray, np.ndarray, np.ndarray],
    unintended: tuple[np.ndarray, np.ndarray, np.ndarray], fighting: np.ndarray | None,
    range_deg: np.ndarray, duration_min: np.ndarray,
    low_drive: tuple[np.ndarray, np.ndarray, np.ndarray], force: np.ndarray,
) -> None:  # fmt: skip
    """The metrics over every sample of an episode, into ``per_ep``."""
    n, starts, counts, multi, nep = lay.n, lay.starts, lay.counts, lay.multi, lay.nep
    push_b, push_t, push_any = pushing
    cnt_all = counts.astype(float)
    pb = _count_at(push_b, starts, n)
    pt = _count_at(push_t, starts, n)
    pboth = _count_at(push_any, starts, n)
    per_ep["effort_without_motion"] = np.where(multi, pboth / cnt_all, np.nan)
    per_ep["effort_without_motionflexion"] = np.where(multi, pb / cnt_all, np.nan)
    per_ep["effort_without_motionextension"] = np.where(multi, pt / cnt_all, np.nan)
    dm = np.where(duration_min > 0, duration_min, np.nan)
    u_all, u_flex, u_ext = unintended
    per_ep["unintended_motion"] = u_all / dm
    per_ep["unintended_motionflexion"] = u_flex / dm
    per_ep["unintended_motionextension"] = u_ext / dm
    for key, v in zip(("", "flexion", "extension"), low_drive, strict=True):
        per_ep[f"low_drive_motion{key}"] = v / dm
    per_ep["interaction_force"] = np.where(multi, force, np.nan)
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


@dataclass
class _Batch:
    """Everything computed over the concatenated episodes (internal)."""

    nep: int
    counts: np.ndarray
    duration_min: np.ndarray
    range_deg: np.ndarray
    mv: dict[str, np.ndarray]  # per movement, including "ep" and "dir" (+1/-1)
    per_ep: dict[str, np.ndarray]  # per episode metric arrays (overall / flex / ext)


def _compute(
    t: np.ndarray,
    a: np.ndarray,
    eb: np.ndarray,
    et: np.ndarray,
    starts: np.ndarray,
    fighting: np.ndarray | None,
    pressure: np.ndarray | None = None,
) -> _Batch:
    lay = Layout.of(t.shape[0], starts)
    v = angular_speed(t, a, lay)
    sp = np.abs(v)
    still = sp <= ONSET_SPEED_DEG_S
    sgn = direction_signs(v)
    mv = movements(t, sgn, lay)

    feats = _movement_features(t, a, eb, et, sp, lay, mv)
    peaks = _speed_peaks(sp, sgn, lay, mv, feats.peak)
    fs_ep = _sampling_rates(t, lay)
    sparc_mv = _movement_sparc(sp, fs_ep, lay, mv, feats.brief)
    rest = _resting(eb, et, lay)
    latency = _onset_latency(t, lay, mv, feats.flex, rest)
    pushing = _pushing(eb, et, still, rest, lay, mv, fs_ep)
    unintended = _unintended(a, rest, lay)
    low_drive = _low_drive(a, eb, et, lay)
    force = _interaction_force(pressure, lay)

    duration_min = (t[lay.last] - t[starts]) / 60.0
    range_deg = np.maximum.reduceat(a, starts) - np.minimum.reduceat(a, starts)
    moved = np.maximum.reduceat(sp, starts) > ONSET_SPEED_DEG_S
    per_ep: dict[str, np.ndarray] = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        _movement_metrics(per_ep, feats, mv, sparc_mv, peaks, latency, moved, duration_min, lay.nep)
        _sample_metrics(
            per_ep, a, eb, et, lay, pushing, unintended, fighting, range_deg, duration_min,
            low_drive, force,
        )  # fmt: skip

    table = {
        "ep": mv.episode,
        "dir": mv.direction,
        "start_s": t[mv.start],
        "end_s": t[mv.end],
        "excursion_deg": feats.excursion,
        "peak_speed_deg_s": feats.peak,
        "sparc": sparc_mv,
        "speed_peaks": peaks,
        "effort": feats.effort,
        "onset_latency_s": latency,
        "brief": feats.brief,
        "reversal": feats.reversal,
    }
    return _Batch(lay.nep, lay.counts, duration_min, range_deg, table, per_ep)


# --------------------------------------------------------------------------- entry points


def _direction_names(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    flex = d > 0
    return (
        np.where(flex, "flexion", "extension").astype(object),
        np.where(flex, "biceps", "triceps").astype(object),
    )


def _rows(per_ep: dict[str, np.ndarray], names: Sequence[str], suffix: str) -> list[dict]:
    """Per episode ``{name: float | None}`` from per-metric arrays (NaN -> None)."""
    columns = []
    for name in names:
        v = per_ep[name + suffix]
        col = v.astype(object)
        col[~np.isfinite(v)] = None
        columns.append(col.tolist())
    return [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]


def outcomes_many(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    starts: Any,
    fighting: Any = None,
    pressure: Any = None,
) -> list[EpisodeOutcomes]:
    """Outcomes of many episodes stored end to end in the same four arrays.

    ``starts``: the index of each episode's first sample (``[0, n_0, n_0 + n_1, ...]``).
    ``fighting``: optional boolean array (same length) of the ``fighting`` annotation.
    ``pressure``: optional ``[2, n]`` pressure channels ``daq_0``, ``daq_1`` (NaN: no
    reading), for ``interaction_force``.
    Raises ``ValueError`` naming the array for non-finite values, unequal lengths,
    time not strictly increasing within an episode, or bad ``starts``.
    """
    t, a, eb, et, st, f = check_input(
        time_s, angle_deg, biceps_effort, triceps_effort, starts, fighting
    )
    p = check_pressure(pressure, t.shape[0])
    if t.shape[0] == 0:
        return []
    b = _compute(t, a, eb, et, st, f, p)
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


def episode_outcomes(
    time_s: Any,
    angle_deg: Any,
    biceps_effort: Any,
    triceps_effort: Any,
    fighting: Any = None,
    pressure: Any = None,
) -> EpisodeOutcomes:
    """Outcomes of one episode (see the package doc for every definition)."""
    n = np.asarray(time_s).reshape(-1).shape[0]
    if n == 0:
        raise ValueError("time_s is empty: an episode needs at least one sample")
    return outcomes_many(time_s, angle_deg, biceps_effort, triceps_effort, [0], fighting, pressure)[
        0
    ]


def segment_movements(
    time_s: Any, angle_deg: Any, biceps_effort: Any, triceps_effort: Any
) -> dict[str, np.ndarray]:
    """The per-movement table of one episode (columns ``MOVEMENT_COLUMNS``)."""
    return episode_outcomes(time_s, angle_deg, biceps_effort, triceps_effort).movements
