"""The dynamic policy, usable on a device: dwell and step limits, and its closed-loop value.

``docs/design/outcomes.md`` ("The dynamic policy, usable on a device"): a policy
``th(s) = argmax_a Q(s, a)`` answers a new pair for every state, 20 times a
second, and may jump across the whole trained range from one sample to the
next.  Neither a device nor a person can follow that.  Here the raw answers are
*held*:

* the pair changes at most once every ``min_dwell_s`` seconds (both thresholds
  change together: one change of the device's setting);
* each threshold moves by at most ``max_step`` device units per change (the
  limit is per threshold: ``|th_new - th_old| <= max_step`` for biceps and for
  triceps);
* both stay inside the trained range (the raw answer is clipped into it first).

The first state sets the pair (the device is switched on with the policy's first
answer, clipped into the range) and counts as a change at time 0: the next change
comes ``min_dwell_s`` later at the earliest.  A change happens only when the
clipped raw answer differs from the pair held; it moves each threshold to the
raw answer, or ``max_step`` towards it when that is further.  Held pairs are not
rounded.  With ``min_dwell_s = 0`` and ``max_step = inf`` the held sequence is
the raw one (clipped into the range), exactly.

Defaults (``DEFAULT_MIN_DWELL_S = 2.0`` s, ``DEFAULT_MAX_STEP = 5.0`` units):

* 5 units is one step of the paper's threshold grid (20..50 by 5) and of the
  lattice a clinic records on: one change never moves a threshold further than
  the neighbouring pair the patient has already tried, and crossing the whole
  paper grid (30 units) takes six changes, at least 10 s;
* 2 s is about one movement phase (a curl's lift or lower lasts 1.6..2 s in the
  simulator, holds 1..2 s; Kwakkel et al. 2019 measure reaching movements of
  that length), so a setting holds for at least a movement, and a change is
  some five to fifteen times slower than the user's reaction lag (0.12..0.45 s),
  slow enough to be felt and followed rather than fought.  A device at 20 Hz
  changes its setting at most every 40 samples.

``ThresholdHold`` applies the limits as a sequence runs (batched over rows, the
simulator's closed loop uses it sample by sample); ``hold_thresholds`` applies
them along one recorded or given sequence of states (the API's ``POST
/models/{id}/policy``).  The policy's closed-loop value on the simulator is
validation's (``models.ground_truth.closed_loop_value``).

Pure numpy; nothing here imports ``backend``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: The sampling interval of the states (s) unless told: the MyoPro logs at 20 Hz.
DEFAULT_DT_S = 0.05
#: Shortest time (s) between two changes of the pair (see the module doc).
DEFAULT_MIN_DWELL_S = 2.0
#: Largest move of one threshold per change, in device units (one paper-grid step).
DEFAULT_MAX_STEP = 5.0
#: The device's threshold range, used when no trained range is given.
DEVICE_RANGE = (0.0, 100.0)
#: Slack (s) when comparing elapsed time with the dwell: clocks summed in floating point.
DWELL_TOLERANCE_S = 1e-9

#: A policy: states ``[m, 3]`` (angle deg, biceps effort, triceps effort) -> thresholds ``[m, 2]``.
PolicyFn = Callable[[np.ndarray], np.ndarray]
Range = Mapping[str, Sequence[float]]


class PolicyLimitError(ValueError):
    """Limits that cannot be used; ``field`` names the parameter at fault."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


def finite_number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PolicyLimitError(f"{name} must be a number, got {value!r}", name)
    return float(value)


@dataclass(frozen=True)
class HoldLimits:
    """Validated dwell and step limits and the range the thresholds stay in."""

    min_dwell_s: float = DEFAULT_MIN_DWELL_S
    max_step: float = DEFAULT_MAX_STEP
    biceps_range: tuple[float, float] = DEVICE_RANGE
    triceps_range: tuple[float, float] = DEVICE_RANGE

    @classmethod
    def make(
        cls,
        *,
        min_dwell_s: float = DEFAULT_MIN_DWELL_S,
        max_step: float | None = DEFAULT_MAX_STEP,
        trained_range: Range | None = None,
        dt_s: float | None = None,
    ) -> HoldLimits:
        """Check and build the limits; ``max_step=None`` means no step limit.

        ``min_dwell_s`` is 0 (the pair may change at every state) or at least one
        state interval ``dt_s`` (when given): a dwell shorter than that would
        not limit anything and is refused as a likely unit mistake.
        ``trained_range`` is ``{"biceps": [lo, hi], "triceps": [lo, hi]}`` (a model
        manifest's ``trained_range``); None = the device range 0..100.
        """
        dwell = finite_number(min_dwell_s, "min_dwell_s")
        if not math.isfinite(dwell) or dwell < 0:
            raise PolicyLimitError(
                f"min_dwell_s must be a finite number of seconds >= 0, got {min_dwell_s!r}",
                "min_dwell_s",
            )
        if dt_s is not None:
            dt = finite_number(dt_s, "dt_s")
            if not math.isfinite(dt) or dt <= 0:
                raise PolicyLimitError(
                    f"dt_s must be a positive finite number of seconds, got {dt_s!r}", "dt_s"
                )
            if 0 < dwell < dt - DWELL_TOLERANCE_S:
                raise PolicyLimitError(
                    f"min_dwell_s {dwell:g} s is shorter than one state interval (dt_s {dt:g} s): "
                    "give 0 for no dwell or at least dt_s",
                    "min_dwell_s",
                )
        step = math.inf if max_step is None else finite_number(max_step, "max_step")
        if math.isnan(step) or step <= 0:
            raise PolicyLimitError(
                f"max_step must be a positive number of device units, got {max_step!r}",
                "max_step",
            )
        ranges = []
        for muscle in ("biceps", "triceps"):
            if trained_range is None:
                ranges.append(DEVICE_RANGE)
                continue
            try:
                lo, hi = (float(v) for v in trained_range[muscle])
            except (KeyError, TypeError, ValueError):
                raise PolicyLimitError(
                    f"trained_range needs {muscle!r}: [lo, hi], got {trained_range!r}",
                    "trained_range",
                ) from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise PolicyLimitError(
                    f"trained_range {muscle} [{lo}, {hi}] is not a finite range with lo <= hi",
                    "trained_range",
                )
            ranges.append((lo, hi))
        return cls(dwell, step, ranges[0], ranges[1])


class ThresholdHold:
    """The limits applied as sequences run: call once per sample with that sample's raw pairs.

    Batched: ``rows`` sequences advance together (the simulator's episodes).
    ``hold(time_s [rows], raw [rows, 2]) -> held [rows, 2]``; times must not
    decrease from one call to the next.  ``changes`` counts the changes made per
    row, the first setting included.  The rule runs on plain floats (a few
    microseconds per row and sample: numpy's per-call overhead would dominate).
    """

    def __init__(self, limits: HoldLimits, rows: int = 1) -> None:
        self.limits = limits
        self.rows = int(rows)
        self._held: list[list[float]] | None = None
        self._last = [-math.inf] * self.rows
        self._changes = [0] * self.rows

    @property
    def changes(self) -> np.ndarray:
        return np.array(self._changes, dtype=np.int64)

    def __call__(self, time_s: np.ndarray, raw: np.ndarray) -> np.ndarray:
        t = np.asarray(time_s, dtype=np.float64).reshape(self.rows).tolist()
        return np.array(self._advance(t, self.targets(raw, self.rows)), dtype=np.float64)

    def targets(self, raw: np.ndarray, rows: int) -> list[list[float]]:
        """Raw answers ``[rows, 2]`` checked and clipped into the range, as plain floats."""
        r = np.asarray(raw, dtype=np.float64).reshape(rows, 2)
        if not np.all(np.isfinite(r)):
            raise ValueError("the policy answered a NaN or infinite threshold")
        lim = self.limits
        lo = [lim.biceps_range[0], lim.triceps_range[0]]
        hi = [lim.biceps_range[1], lim.triceps_range[1]]
        return np.clip(r, lo, hi).tolist()

    def _advance(self, t: list[float], target: list[list[float]]) -> list[list[float]]:
        """The rule itself, one sample of every row: the pairs held after it."""
        if self._held is None:
            self._held = [list(p) for p in target]
            self._last = list(t)
            self._changes = [1] * self.rows
            return self._held
        dwell = self.limits.min_dwell_s - DWELL_TOLERANCE_S
        step = self.limits.max_step
        for j, (want, now) in enumerate(zip(target, self._held, strict=True)):
            if want != now and t[j] - self._last[j] >= dwell:
                for m in (0, 1):
                    d = want[m] - now[m]
                    now[m] = want[m] if abs(d) <= step else now[m] + (step if d > 0 else -step)
                self._last[j] = t[j]
                self._changes[j] += 1
        return self._held


def hold_thresholds(
    raw: np.ndarray,
    *,
    dt_s: float = DEFAULT_DT_S,
    min_dwell_s: float = DEFAULT_MIN_DWELL_S,
    max_step: float | None = DEFAULT_MAX_STEP,
    trained_range: Range | None,
) -> np.ndarray:
    """The pairs a device sets along a sequence of states, from the policy's raw answers.

    ``raw [n, 2]`` (biceps, triceps) is the policy's answer per state; states are
    ``dt_s`` apart (state ``i`` at ``i * dt_s``).  Returns ``[n, 2]``: changes at
    most every ``min_dwell_s``, by at most ``max_step`` per threshold and change
    (None: no step limit), always inside ``trained_range`` (see the module doc).
    """
    r = np.asarray(raw, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 2:
        raise ValueError(f"raw thresholds must be [n, 2] (biceps, triceps), got {r.shape}")
    limits = HoldLimits.make(
        min_dwell_s=min_dwell_s, max_step=max_step, trained_range=trained_range, dt_s=dt_s
    )
    hold = ThresholdHold(limits, rows=1)
    targets = hold.targets(r, r.shape[0])
    times = (np.arange(r.shape[0], dtype=np.float64) * float(dt_s)).tolist()
    out = [tuple(hold._advance([t], [p])[0]) for t, p in zip(times, targets, strict=True)]
    return np.array(out, dtype=np.float64).reshape(r.shape)
