"""Outcome metrics: what an episode did for the person, from the logged angle and efforts.

Pure numpy; nothing here imports ``backend`` or knows an episode class.  Every
function takes plain arrays (``time_s``, ``angle_deg``, ``biceps_effort``,
``triceps_effort`` and optionally a boolean ``fighting`` annotation), so the same
code serves uploads, the migration, the simulator's validation and notebooks.
Design: ``docs/design/outcomes.md`` ("Outcome metrics", "Validated, not assumed").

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
* ``OUTCOMES_VERSION``: bump it whenever a definition or constant changes.

Modules
-------
``registry`` (the metrics, their constants, the movement table's columns),
``segmentation`` (input checks, speed, movements), ``rest`` (resting bands), ``sparc``,
``compute`` (``outcomes_many``: the named steps over a batch), ``pairs`` (per-pair
intervals, on ``models.stats``), ``serialise`` (``EpisodeOutcomes`` and its stored
forms).  Import from ``models.outcomes``: these names are its interface.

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

from models.outcomes.compute import episode_outcomes, outcomes_many, segment_movements
from models.outcomes.pairs import pair_outcomes
from models.outcomes.registry import (
    BRIEF_DEG,
    BRIEF_S,
    DIRECTIONS,
    LOW_DRIVE_RANGE,
    LOW_DRIVE_SHARE,
    MAX_EFFORT,
    MAX_SPAN_DEG,
    MERGE_PAUSE_S,
    METRIC_NAMES,
    METRICS,
    MIN_DURATION_S,
    MIN_REST_SPREAD,
    MOVEMENT_COLUMNS,
    ONSET_SPEED_DEG_S,
    OUTCOMES_VERSION,
    PEAK_MIN_SHARE,
    PUSH_MARGIN_S,
    REST_BAND_SPREADS,
    REST_LOW_QUANTILE,
    REST_QUANTILE,
    REVERSAL_MAX_S,
    REVERSAL_PAUSE_S,
    SPARC_AMP_TH,
    SPARC_FC_HZ,
    SPARC_PADLEVEL,
    WELL_ABOVE_SPREADS,
    Metric,
    metric_registry,
)
from models.outcomes.rest import low_drive, resting_bands, undriven_steps
from models.outcomes.serialise import EpisodeOutcomes, movement_arrays, movement_tables
from models.outcomes.sparc import sparc
from models.stats import Support, interval, t975, within_support

__all__ = [
    "BRIEF_DEG",
    "BRIEF_S",
    "DIRECTIONS",
    "LOW_DRIVE_RANGE",
    "LOW_DRIVE_SHARE",
    "MAX_EFFORT",
    "MAX_SPAN_DEG",
    "MERGE_PAUSE_S",
    "METRICS",
    "METRIC_NAMES",
    "MIN_DURATION_S",
    "MIN_REST_SPREAD",
    "MOVEMENT_COLUMNS",
    "ONSET_SPEED_DEG_S",
    "OUTCOMES_VERSION",
    "PEAK_MIN_SHARE",
    "PUSH_MARGIN_S",
    "REST_BAND_SPREADS",
    "REST_LOW_QUANTILE",
    "REST_QUANTILE",
    "REVERSAL_MAX_S",
    "REVERSAL_PAUSE_S",
    "SPARC_AMP_TH",
    "SPARC_FC_HZ",
    "SPARC_PADLEVEL",
    "WELL_ABOVE_SPREADS",
    "EpisodeOutcomes",
    "Metric",
    "Support",
    "episode_outcomes",
    "interval",
    "low_drive",
    "metric_registry",
    "movement_arrays",
    "movement_tables",
    "outcomes_many",
    "pair_outcomes",
    "resting_bands",
    "segment_movements",
    "sparc",
    "t975",
    "undriven_steps",
    "within_support",
]
