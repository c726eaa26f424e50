"""Writers for the upload formats (used by the simulator CLI and tests).

Episodes are :class:`models.episode.Episode` (a simulated one is too). Every
writer's output re-imports through ``ingest()`` into the same episodes:

* canonical: bit-identical float64 arrays (shortest round-trip repr), task,
  thresholds, gains;
* model-data: thresholds, sample counts, angle and efforts exactly; time to
  about 1e-9 s (the device clock offset is added and removed again); task only
  when the file needs a task column (episodes of different tasks);
* raw: thresholds, sample counts, gains; efforts and positions are integers in
  the device's stream, so they come back rounded;
* annotated lab log (``docs/design/session-data.md``): short names, a ``START``
  marker row and the annotation channels; thresholds, gains, sample counts, angle,
  efforts and channels exactly, time to about 1e-9 s (device clock).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from itertools import chain, repeat
from typing import Any

import numpy as np

from backend.csvsafe import cell
from backend.ingest.aliases import REQUIRED, THRESHOLDS
from models.episode import CHANNEL_LABELS, CHANNELS, Episode

CANONICAL_COLUMNS = (*REQUIRED, *THRESHOLDS, "task", "episode")

_IMU = ("accl_x", "accl_y", "accl_z", "gyro_x", "gyro_y", "gyro_z", "mag_x", "mag_y", "mag_z")
MODEL_DATA_ELBOW = (
    "device_type",
    "time",
    "pose",
    "Bi_cl_effort",
    "Tr_op_effort",
    "Bi_cl_E_T",
    "Tr_op_E_T",
)
MODEL_DATA_HAND = (
    "device_type_H",
    "time_H",
    "pose_H",
    "Cl_cl_effort",
    "Op_op_effort",
    "Cl_cl_E_T",
    "Op_op_E_T",
)

# Dual Mode parameters other than the thresholds, as in the field logs
_PARAM_PREFIX = "3, 100.00, 100.00"
_PARAM_SUFFIX = "60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50"


def _num(x: float) -> str:
    """Shortest exact text for a float, without a trailing ``.0``."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _quote(s: str) -> str:
    if any(c in s for c in ',;\t"\n\r') or s != s.strip():
        return '"' + s.replace('"', '""') + '"'
    return s


def _strings(v: Any) -> list[str]:
    """Cells of one column: floats as their shortest round-trip repr (NaN empty).

    Text cells are made safe for spreadsheets (``backend.csvsafe.cell``) and quoted.
    A list of str is taken as already formatted cells (numbers and fixed codes).
    """
    if isinstance(v, list) and (not v or isinstance(v[0], str)):
        return v
    a = np.asarray(v)
    if a.dtype.kind == "f":
        vals = a.astype(np.float64, copy=False).tolist()
        if np.isnan(a).any():
            return ["" if x != x else repr(x) for x in vals]
        return list(map(repr, vals))
    if a.dtype.kind in "iub":
        return list(map(str, a.tolist()))
    return [_quote(cell(str(x))) for x in a.tolist()]


class _PerEpisode:
    """A column constant within each episode: formatted once per episode."""

    def __init__(self, values: Sequence[Any], lens: np.ndarray) -> None:
        self.values, self.lens = list(values), lens

    def strings(self) -> list[str]:
        cells = _strings(
            np.asarray(self.values, dtype=object if isinstance(self.values[0], str) else None)
        )
        return list(
            chain.from_iterable(repeat(c, int(n)) for c, n in zip(cells, self.lens, strict=True))
        )


def _csv_bytes(cols: dict[str, Any]) -> bytes:
    """A CSV from named columns, vectorised per column (no DataFrame.to_csv)."""
    header = ",".join(_quote(c) for c in cols)
    cells = [c.strings() if isinstance(c, _PerEpisode) else _strings(c) for c in cols.values()]
    body = "\n".join(map(",".join, zip(*cells, strict=True)))
    return (header + "\n" + body + ("\n" if body else "")).encode("utf-8")


# ---------------------------------------------------------------- canonical


def to_canonical_csv(episodes: Iterable[Episode]) -> bytes:
    """exotune's canonical CSV, one ``episode`` number per episode (1-based).

    Gains columns are added when any episode knows its gains (empty cells for
    the others), and the optional channels (``daq_0``, ``daq_1``, ``intention``,
    ``fighting``, ``tuning_needed``) when any episode has them, annotations as
    their labels. Re-import gives back bit-identical float64 arrays.
    """
    eps = list(episodes)
    if not eps:
        return (",".join(CANONICAL_COLUMNS) + "\n").encode()
    lens = np.array([len(e.time_s) for e in eps], dtype=np.int64)

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(e, attr) for e in eps])

    def rep(vals: Sequence[Any]) -> _PerEpisode:
        return _PerEpisode(vals, lens)

    cols: dict[str, Any] = {
        "time_s": cat("time_s"),
        "angle_deg": cat("angle_deg"),
        "biceps_effort": cat("biceps_effort"),
        "triceps_effort": cat("triceps_effort"),
        "biceps_threshold": rep([float(e.biceps_threshold) for e in eps]),
        "triceps_threshold": rep([float(e.triceps_threshold) for e in eps]),
        "task": rep([str(e.task) for e in eps]),
        "episode": rep(list(range(1, len(eps) + 1))),
    }
    gains = [(e.biceps_gain, e.triceps_gain) for e in eps]
    if any(b is not None or t is not None for b, t in gains):
        cols["biceps_gain"] = rep([np.nan if b is None else b for b, _ in gains])
        cols["triceps_gain"] = rep([np.nan if t is None else t for _, t in gains])
    for name in CHANNELS:
        if any(name in e.channels for e in eps):
            v = np.concatenate([e.channels.get(name, np.full(len(e.time_s), np.nan)) for e in eps])
            cols[name] = _labels(name, v) if name in CHANNEL_LABELS else v
    return _csv_bytes(cols)


def _labels(name: str, codes: np.ndarray) -> list[str]:
    """An annotation channel's cells: its labels (``CHANNEL_LABELS``), empty where NaN.

    Labels are text cells like any other (``backend.csvsafe.cell``, quoted), formatted
    once per label.
    """
    labels = np.array(["", *(_quote(cell(x)) for x in CHANNEL_LABELS[name])], dtype=object)
    idx = np.where(np.isnan(codes), 0, np.nan_to_num(codes) + 1).astype(np.int64)
    return labels[idx].tolist()


# ---------------------------------------------------------------- model data


def _layout(eps: list[Episode], start_time: float, gap_s: float) -> tuple[list[np.ndarray], float]:
    """Device-clock times per episode: contiguous when the pair changes, else a gap."""
    out: list[np.ndarray] = []
    t0 = float(start_time)
    prev: tuple[float, float, str] | None = None
    last_end: float | None = None
    for e in eps:
        ts = e.time_s
        key = (float(e.biceps_threshold), float(e.triceps_threshold), str(e.task))
        if last_end is not None:
            step = float(np.median(np.diff(ts))) if ts.shape[0] > 1 else 0.05
            t0 = last_end + (gap_s if key == prev else min(max(step, 0.001), 0.5))
        dev = t0 + (ts - ts[0]) if ts.shape[0] else ts
        out.append(dev)
        last_end = float(dev[-1]) if ts.shape[0] else t0
        prev = key
    return out, t0


def to_model_data_csv(
    episodes: Iterable[Episode],
    *,
    start_time: float = 1812.304521977,
    seed: int = 0,
    gap_s: float = 2.0,
    task_column: bool | None = None,
) -> bytes:
    """A research "model data" log: elbow columns, IMU columns with noise, the
    hand controller's ``_H`` column group, per-row thresholds ``Bi_cl_E_T`` /
    ``Tr_op_E_T`` and a device clock starting at ``start_time``.

    Consecutive episodes with the same thresholds are separated by ``gap_s``
    (> 1 s) so they segment apart; otherwise the log is contiguous, thresholds
    changing mid-stream as on the device. ``task_column``: None = only when
    the episodes' tasks differ.
    """
    eps = [e for e in episodes if len(e.time_s)]
    rng = np.random.default_rng(seed)
    times, _ = _layout(eps, start_time, gap_s)
    n = int(sum(len(t) for t in times))
    lens = np.array([len(t) for t in times], dtype=np.int64)

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(e, attr) for e in eps]) if eps else np.zeros(0)

    t = np.concatenate(times) if eps else np.zeros(0)
    cols: dict[str, Any] = {
        "device_type": ["E"] * n,
        "time": t,
        "pose": cat("angle_deg"),
        "Bi_cl_effort": cat("biceps_effort"),
        "Tr_op_effort": cat("triceps_effort"),
        "Bi_cl_E_T": _PerEpisode([float(e.biceps_threshold) for e in eps], lens),
        "Tr_op_E_T": _PerEpisode([float(e.triceps_threshold) for e in eps], lens),
        "IMU_id_E": ["415.0"] * n,
    }
    for name in _IMU:
        cols[f"{name}_E"] = [f"{x:.6f}" for x in rng.normal(0.0, 4.0, n).tolist()]
    cols["device_type_H"] = ["H"] * n
    cols["time_H"] = t + 0.0038
    cols["pose_H"] = ["83.0"] * n
    cols["Cl_cl_effort"] = rng.integers(0, 30, n).astype(np.float64)
    cols["Op_op_effort"] = rng.integers(0, 10, n).astype(np.float64)
    cols["Cl_cl_E_T"] = ["50"] * n
    cols["Op_op_E_T"] = ["50"] * n
    cols["IMU_id_H"] = ["782.0"] * n
    for name in _IMU:
        cols[f"{name}_H"] = [f"{x:.6f}" for x in rng.normal(0.0, 4.0, n).tolist()]
    tasks = {str(e.task) for e in eps}
    if task_column or (task_column is None and len(tasks) > 1):
        cols["task"] = _PerEpisode([str(e.task) for e in eps], lens)
    return _csv_bytes(cols)


# ---------------------------------------------------------------- annotated lab log

#: The annotated lab log's columns before its channels (``docs/design/session-data.md``).
ANNOTATED_COLUMNS = ("time", "e_b", "e_t", "et_b", "et_t", "gb", "gt", "pose")


def to_annotated_lab_csv(
    episodes: Iterable[Episode], *, start_time: float = 98.945, gap_s: float = 2.0
) -> bytes:
    """An annotated lab log: ``ANNOTATED_COLUMNS``, then the channels any episode has
    (``daq_0``, ``daq_1``, ``intention``, ``fighting``, ``tuning_needed``; labels as
    text, an empty cell where NaN), opening with the ``START`` marker row.

    Episodes lie on one device clock from ``start_time``, contiguous when the pair
    changes, ``gap_s`` apart when it does not (so they segment apart).  Gains are
    written as 1.0 when an episode does not know them.
    """
    eps = [e for e in episodes if len(e.time_s)]
    times, _ = _layout(eps, start_time, gap_s)
    lens = np.array([len(t) for t in times], dtype=np.int64)

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(e, attr) for e in eps]) if eps else np.zeros(0)

    def per_ep(values: Sequence[float]) -> _PerEpisode:
        return _PerEpisode([float(v) for v in values], lens)

    names = [c for c in CHANNELS if any(c in e.channels for e in eps)]
    cols: dict[str, Any] = {
        "time": np.concatenate(times) if eps else np.zeros(0),
        "e_b": cat("biceps_effort"),
        "e_t": cat("triceps_effort"),
        "et_b": per_ep([e.biceps_threshold for e in eps]),
        "et_t": per_ep([e.triceps_threshold for e in eps]),
        "gb": per_ep([1.0 if e.biceps_gain is None else e.biceps_gain for e in eps]),
        "gt": per_ep([1.0 if e.triceps_gain is None else e.triceps_gain for e in eps]),
        "pose": cat("angle_deg"),
    }
    for name in names:
        v = np.concatenate([e.channels.get(name, np.full(len(e.time_s), np.nan)) for e in eps])
        cols[name] = _labels(name, v) if name in CHANNEL_LABELS else v
    body = _csv_bytes(cols).decode("utf-8")
    header, _, rows = body.partition("\n")
    if not eps:
        return (header + "\n").encode("utf-8")
    first = eps[0]
    marker = ["START", "0", "0", _num(first.biceps_threshold), _num(first.triceps_threshold)]
    marker += [_num(first.biceps_gain or 1.0), _num(first.triceps_gain or 1.0), "0"]
    marker += [CHANNEL_LABELS[c][0] if c in CHANNEL_LABELS else "0.0" for c in names]
    return (header + "\n" + ",".join(marker) + "\n" + rows).encode("utf-8")


# ---------------------------------------------------------------- raw stream log


def _param_line(b: float, t: float) -> str:
    return f"{_PARAM_PREFIX}, {_num(b)}, {_num(t)}, {_PARAM_SUFFIX}"


def to_raw_log(
    episodes: Iterable[Episode],
    *,
    gains: tuple[float, float] | None = None,
    start_time: float = 907.551200301,
    seed: int = 0,
    hand_every: int = 3,
    gap_s: float = 2.0,
    extra_columns: int = 0,
    crlf: bool = False,
) -> bytes:
    """A headerless raw stream log.

    A gains line (``gains``, else each episode's own gains, else 10.0 10.0;
    repeated when they change), a 15-field Dual Mode parameter line before
    each episode whose pair differs from the previous one, ``E`` rows
    (``device_type,time,tricep_emg,bicep_emg,tricep_effort,bicep_effort,
    joint_position,battery_current,sync_bit`` plus ``extra_columns``) and,
    every ``hand_every`` elbow rows, an ``H`` row with a leading NUL byte.
    Episodes are separated by ``gap_s`` (> 1 s) of silence so they segment.
    Efforts and positions are written as integers (rounded).
    """
    eps = [e for e in episodes if len(e.time_s)]
    rng = np.random.default_rng(seed)
    out: list[str] = []
    cur_gains: tuple[float, float] | None = None
    cur_pair: tuple[float, float] | None = None
    t0 = float(start_time)
    extra = "".join(f",{i}" for i in range(extra_columns))
    for e in eps:
        g = gains
        if g is None:
            gb, gt = e.biceps_gain, e.triceps_gain
            g = (gb if gb is not None else 10.0, gt if gt is not None else 10.0)
        g = (float(g[0]), float(g[1]))
        if g != cur_gains:
            out.append(
                f"{g[0]:.1f} {g[1]:.1f}"
                if all(x * 10 == int(x * 10) for x in g)
                else f"{_num(g[0])} {_num(g[1])}"
            )
            cur_gains = g
        pair = (float(e.biceps_threshold), float(e.triceps_threshold))
        if pair != cur_pair:
            out.append(_param_line(*pair))
            cur_pair = pair
        ts = e.time_s
        dev = t0 + (ts - ts[0])
        n = ts.shape[0]
        tri = np.rint(e.triceps_effort).astype(np.int64)
        bi = np.rint(e.biceps_effort).astype(np.int64)
        pos = np.rint(e.angle_deg).astype(np.int64)
        batt: list[int] = np.asarray(rng.integers(110, 190, n)).tolist()
        times = [f"{x:.9f}" for x in dev.tolist()]
        hand = rng.integers(0, 25, (n, 4)).tolist() if hand_every > 0 else []
        rows: list[str] = []
        for i, (tm, a, b, p, c) in enumerate(
            zip(times, tri.tolist(), bi.tolist(), pos.tolist(), batt, strict=True)
        ):
            rows.append(f"E,{tm},{a},{b},{a},{b},{p},{c},0{extra}")
            if hand_every > 0 and i % hand_every == hand_every - 1 and i + 1 < n:
                h = hand[i]
                ht = (dev[i] + dev[i + 1]) / 2.0
                rows.append(f"\x00H,{ht:.9f},{h[0]},{h[1]},{h[2]},{h[3]},80,150,0{extra}")
        out.extend(rows)
        t0 = float(dev[-1]) + float(gap_s)
    nl = "\r\n" if crlf else "\n"
    return (nl.join(out) + nl).encode("utf-8") if out else b""
