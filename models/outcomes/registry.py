"""The metric registry: every outcome metric's definition, its constants and the movement table's columns.

Bump ``OUTCOMES_VERSION`` on any change of a definition or constant here: stored
outcomes are recomputed (``backend.outcomes.service.refresh``).  The definitions are in the
package doc (``models.outcomes``) and in ``docs/design/outcomes.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from models.episode import ANGLE_ACCEPTED, EFFORT_RANGE
from models.stats import Support

#: Bump on any change of a definition or constant below: stored outcomes are recomputed.
OUTCOMES_VERSION = 2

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

#: Low-drive motion: the driving muscle's own range in the episode runs from its
#: ``LOW_DRIVE_RANGE`` quantiles; a step counts when that muscle's effort lies below
#: ``LOW_DRIVE_SHARE`` of the way up it.  Chosen on the training population (seed 101;
#: ``bench/validate_unintended.py``), reported on 202 and 303.
LOW_DRIVE_RANGE = (0.10, 0.99)
LOW_DRIVE_SHARE = 0.4
DIRECTIONS = ("flexion", "extension")
#: Whole effort units 0..100: the bins of the resting-band quantiles.
EFFORT_LEVELS = 101

#: The widest angle span a log can hold: the device's 0..135 deg plus the 5 deg of slack
#: either side that uploads accept (``models.episode.ANGLE_ACCEPTED``).
MAX_SPAN_DEG = ANGLE_ACCEPTED[1] - ANGLE_ACCEPTED[0]
#: One muscle's effort in device units (``models.episode.EFFORT_RANGE``).
MAX_EFFORT = EFFORT_RANGE[1]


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
        "Kwakkel et al. 2019 (movement amount); exotune docs/design/outcomes.md (progress).",
        per_direction=False,
        support=(0.0, None),
    ),
    Metric(
        "effort_mean",
        "effort units",
        "lower",
        "Effort spent: the mean over every sample of biceps plus triceps effort, "
        "whether or not the arm moved.",
        "exotune docs/design/outcomes.md (effort spent; the ground truth's effort term).",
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
        "exotune (device effort, 0..100); docs/design/outcomes.md.",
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
        "exotune; docs/design/outcomes.md (the threshold is out of reach).",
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
        "exotune; docs/design/outcomes.md.",
        support=(0.0, None),
    ),
    Metric(
        "low_drive_motion",
        "deg/min",
        "lower",
        "Angle travelled per minute while the muscle that drives the motion's direction "
        "(biceps for flexion, triceps for extension) is below "
        f"{LOW_DRIVE_SHARE:.0%} of its own range in the episode (from its "
        f"{LOW_DRIVE_RANGE[0]:.0%} to its {LOW_DRIVE_RANGE[1]:.0%} quantile): motion the "
        "person's effort did not drive, including motion that noise or tone triggered "
        "above the resting band.",
        "exotune (issue 25); docs/design/outcomes.md (validated against the simulator's "
        "unintended motion and fighting share).",
        support=(0.0, None),
    ),
    Metric(
        "interaction_force",
        "sensor units",
        "lower",
        "Mean over samples of the pressure between arm and brace: |daq_0 - its median| + "
        "|daq_1 - its median| in the episode (only when the log carries daq_0 and daq_1).",
        "exotune; docs/design/session-data.md (annotated lab logs).",
        per_direction=False,
        support=(0.0, None),
    ),
    Metric(
        "fighting_share",
        "share",
        "lower",
        "Share of samples annotated 'fighting' (only when the log carries the annotation).",
        "exotune; docs/design/session-data.md (annotated lab logs).",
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
