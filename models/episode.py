"""The one episode type: what ingestion produces, storage reads back, and analysis,
training and the simulator use.

An episode is a stretch of elbow samples with constant thresholds, task and
gains, in device units (angle in degrees, efforts and thresholds 0-100).
Arrays are float64 of equal length; ``time_s`` starts at 0 and increases.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import InitVar, dataclass, field

import numpy as np

#: Device units: effort 0-100 per muscle, the elbow's angle 0-135 degrees; an upload
#: accepts angles up to ``ANGLE_SLACK`` outside that (sensor offset), ``ANGLE_ACCEPTED``.
EFFORT_RANGE = (0.0, 100.0)
ANGLE_RANGE = (0.0, 135.0)
ANGLE_SLACK = 5.0
ANGLE_ACCEPTED = (ANGLE_RANGE[0] - ANGLE_SLACK, ANGLE_RANGE[1] + ANGLE_SLACK)

#: The per-sample arrays every episode has, in storage order.
ARRAYS = ("time_s", "angle_deg", "biceps_effort", "triceps_effort")

#: The optional per-sample channels (``Episode.channels``) ingestion keeps, in file order:
#: the two interaction-force (pressure) sensors between arm and brace, and the
#: annotations some lab logs derive from them. All are float64; NaN is "not given".
CHANNELS = ("daq_0", "daq_1", "intention", "fighting", "tuning_needed")

#: How text annotations are stored: the label's index in its tuple (the first
#: label is the one files write). ``intention`` is the direction the person
#: pushes (0 no, 1 biceps/flexion, 2 triceps/extension); ``fighting`` is 1.0
#: when the person pushes against the brace's motion, 0.0 when not;
#: ``tuning_needed`` 1.0 when the log says the settings need tuning.
CHANNEL_LABELS: dict[str, tuple[str, ...]] = {
    "intention": ("no", "bicep", "tricep"),
    "fighting": ("False", "True"),
    "tuning_needed": ("False", "True"),
}


@dataclass
class Episode:
    """One recorded (or simulated) episode.

    ``index`` is its position in its file (0-based), ``id`` its database id once
    stored, ``first_row`` the 1-based file line of its first sample, ``flags``
    what ingestion found (e.g. ``"short"``: left out of training). ``channels``
    holds optional extra per-sample arrays (e.g. ``daq_0``, ``intention``) of the
    same length; empty unless the source has them.
    """

    task: str
    biceps_threshold: float
    triceps_threshold: float
    time_s: np.ndarray
    angle_deg: np.ndarray
    biceps_effort: np.ndarray
    triceps_effort: np.ndarray
    biceps_gain: float | None = None
    triceps_gain: float | None = None
    index: int = 0
    id: int | str | None = None
    first_row: int | None = None
    flags: list[str] = field(default_factory=list)
    channels: dict[str, np.ndarray] = field(default_factory=dict)
    #: the caller guarantees what ``__post_init__`` checks: 1-D float64 arrays of one
    #: length, the four series finite (ingestion, which checked every value)
    checked: InitVar[bool] = False

    def __post_init__(self, checked: bool = False) -> None:
        if checked:
            self.biceps_threshold = float(self.biceps_threshold)
            self.triceps_threshold = float(self.triceps_threshold)
            return
        for name in ARRAYS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64).reshape(-1))
        self.channels = {
            k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in self.channels.items()
        }
        n = len(self.time_s)
        for name, a in (*((f, getattr(self, f)) for f in ARRAYS[1:]), *self.channels.items()):
            if len(a) != n:
                raise ValueError(
                    f"episode {self.label}: {name} has {len(a)} samples, time_s has {n}"
                )
        for name in ARRAYS:
            a = getattr(self, name)
            # a finite sum proves every value finite, without a mask per array
            if not math.isfinite(a.sum()) and not np.isfinite(a).all():
                raise ValueError(f"episode {self.label}: {name} has NaN or infinite values")
        self.biceps_threshold = float(self.biceps_threshold)
        self.triceps_threshold = float(self.triceps_threshold)

    @property
    def label(self) -> str:
        """How messages name the episode: its id when stored, else its index."""
        return repr(self.id) if self.id is not None else f"#{self.index}"

    @property
    def pair(self) -> tuple[float, float]:
        return (self.biceps_threshold, self.triceps_threshold)

    @property
    def samples(self) -> int:
        return int(self.time_s.shape[0])

    def __len__(self) -> int:
        return self.samples

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if self.samples else 0.0

    @property
    def sample_rate_hz(self) -> float | None:
        n = self.samples
        if n < 2:
            return None
        # the median of the steps (as np.median: the middle one, or the mean of the two
        # middle ones), by one partition: np.median's overhead, a thousand times for a
        # 1,000-episode upload, was 0.1-0.4 s of it
        lo, hi = (n - 2) // 2, (n - 1) // 2
        t = self.time_s
        steps = t[1:] - t[:-1]
        steps.partition((lo, hi))
        dt = float(steps[lo]) if lo == hi else (float(steps[lo]) + float(steps[hi])) / 2
        return 1.0 / dt if dt > 0 else None

    def content_hash(self) -> str:
        """SHA-256 of the numbers that matter for learning (not the id, time or flags)."""
        h = hashlib.sha256()
        meta = json.dumps(
            [
                str(self.task),
                self.biceps_threshold,
                self.triceps_threshold,
                self.biceps_gain,
                self.triceps_gain,
            ]
        )
        h.update(meta.encode())
        for a in (self.angle_deg, self.biceps_effort, self.triceps_effort):
            h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
        return h.hexdigest()
