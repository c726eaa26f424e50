"""Reward functions: named, pluggable functions of ``(s, a, s')``.

Two rewards are registered (:data:`REWARDS`): ``clinical`` (the default for new
models, below) and ``paper`` (kept to reproduce the paper).

The seed paper (Findik, Coco & Azadeh, "Investigating Adaptive Tuning of Assistive
Exoskeletons using Offline Reinforcement Learning: Challenges and Insights", "Reward
function design") rewards a threshold by how close it sits to the effort difference
the user actually produced::

    dE = |E_b - E_t|                  dominant minus opposing effort
    dominant = biceps if E_b >= E_t   (a tie counts as biceps-dominant)
    d  = |dE - th_dominant|
    r  = exp(-d / c)

``c`` is not given in the paper; it is a parameter (default 10 effort units)
recorded with every model.  The team reward is split so that the agents'
rewards sum to it: the dominant muscle's agent gets ``r``, the other 0.

The clinical reward (``clinical``; ``docs/design/outcomes.md``, "MQF on the objective")
is the per-transition form of the episode score of :mod:`models.objective` with
the ``balanced`` weights of before ADR 0030 (``clinical_reward_weights``: per transition,
today's ``balanced`` weighs motion so much that the guard's gains were too uncertain to back
any change): its metrics (a weight of 0 for those it does not weigh), those weights and the
objective's fixed reference centres and scales (``models/objective_defaults.json``)::

    v      = |angle' - angle| / (t' - t) * 60                  deg/min on this step
    rest   = both efforts at s inside their resting bands      (models.outcomes)
    push   = |angle' - angle| / (t' - t) <= onset speed and an effort at s well above rest
    low    = the muscle driving the step's direction is below its low-drive cut at s
    r      = ( - w_effort     * ((E_b + E_t)    - c_effort)     / s_effort
               + w_path       * (v              - c_path)       / s_path
               - w_unintended * (rest * v       - c_unintended) / s_unintended
               - w_push       * (push           - c_push)       / s_push
               - w_low_drive  * (low * v        - c_low_drive)  / s_low_drive ) / sum(w)

The mean of ``r`` over an episode's transitions is the objective's score of
that episode before its per-metric clips: ``effort_mean``, ``path_per_min``,
``unintended_motion`` and ``low_drive_motion`` average exactly this way over the
steps (the effort over the source samples), and ``effort_without_motion``
approximately (per step, without the metric's 0.5 s margin around movements).
A metric on the log scale is linearised at its reference centre; one on its own
scale (``models.objective.linear_scale``, ADR 0030) is used as it is.
One scale differs, on purpose: the reference population's ``unintended_motion``
has median and spread 0, so its stored scale is a floor (1e-6 deg/min) that
makes the episode score a step function of any unintended motion; a
per-transition reward cannot be one, so the reward scales unintended motion
like all motion (``path_per_min``'s scale, the same unit).  The parameters
(weights, centres, scales, the onset speed) are recorded with every model.
The team reward is split so that the agents' rewards sum to it: each agent
gets its own muscle's effort term, the dominant muscle's agent the motion terms.

Every function here works on numpy arrays in *device units* (angle in degrees,
efforts and thresholds 0-100) and broadcasts, so the backend's summary, the
dataset builder and the evaluators all call the same code.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DEFAULT_C = 10.0


def paper_agent_rewards(
    biceps_effort: np.ndarray,
    triceps_effort: np.ndarray,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    *,
    c: float = DEFAULT_C,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-agent rewards ``(r_biceps, r_triceps)``; they sum to the team reward."""
    if not c > 0:
        raise ValueError(f"reward constant c must be positive, got {c!r}")
    e_b = np.asarray(biceps_effort, dtype=np.float64)
    e_t = np.asarray(triceps_effort, dtype=np.float64)
    th_b = np.asarray(biceps_threshold, dtype=np.float64)
    th_t = np.asarray(triceps_threshold, dtype=np.float64)
    biceps_dominant = e_b >= e_t
    d_e = np.abs(e_b - e_t)
    th_dom = np.where(biceps_dominant, th_b, th_t)
    r = np.exp(-np.abs(d_e - th_dom) / c)
    zero = np.zeros_like(r)
    return np.where(biceps_dominant, r, zero), np.where(biceps_dominant, zero, r)


def paper_reward(
    biceps_effort: np.ndarray,
    triceps_effort: np.ndarray,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    *,
    c: float = DEFAULT_C,
) -> np.ndarray:
    """Team reward ``exp(-|dE - th_dominant| / c)`` in [0, 1]."""
    r_b, r_t = paper_agent_rewards(
        biceps_effort, triceps_effort, biceps_threshold, triceps_threshold, c=c
    )
    return r_b + r_t


AgentRewardFn = Callable[..., tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Samples:
    """One side (``s`` or ``s'``) of a batch of transitions, device units, arrays that broadcast.

    ``biceps_rest`` / ``triceps_rest``: the effort sits in its episode's resting
    band; ``biceps_high`` / ``triceps_high``: well above rest
    (:func:`models.outcomes.resting_bands`); ``biceps_low`` / ``triceps_low``: the
    muscle is not driving (:func:`models.outcomes.low_drive`).  Rewards that do not
    need them (the paper's) ignore them.
    """

    angle_deg: np.ndarray
    biceps_effort: np.ndarray
    triceps_effort: np.ndarray
    time_s: np.ndarray | None = None
    biceps_rest: np.ndarray | None = None
    triceps_rest: np.ndarray | None = None
    biceps_high: np.ndarray | None = None
    triceps_high: np.ndarray | None = None
    biceps_low: np.ndarray | None = None
    triceps_low: np.ndarray | None = None


@dataclass(frozen=True)
class RewardSpec:
    """A named reward with its parameters, as recorded in a model's manifest."""

    name: str = "paper"
    params: dict[str, Any] = field(default_factory=lambda: {"c": DEFAULT_C})

    @classmethod
    def make(cls, name: str, *, c: float = DEFAULT_C) -> RewardSpec:
        """The spec of a registered reward with its parameters (``c`` for ``paper``)."""
        if name not in REWARDS:
            raise ValueError(f"unknown reward {name!r}; known: {sorted(REWARDS)}")
        if name == "paper":
            return cls(name, {"c": float(c)})
        return cls(name, clinical_params())

    def agent_rewards(
        self,
        s: Samples,
        biceps_threshold: np.ndarray | float,
        triceps_threshold: np.ndarray | float,
        s2: Samples,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-agent rewards of the transitions ``(s, a, s')``; they sum to the team reward."""
        fn = REWARDS.get(self.name)
        if fn is None:
            raise ValueError(f"unknown reward {self.name!r}; known: {sorted(REWARDS)}")
        return fn(s, biceps_threshold, triceps_threshold, s2, **self.params)

    def team_reward(self, *args: Any) -> np.ndarray:
        r_b, r_t = self.agent_rewards(*args)
        return r_b + r_t

    def as_dict(self) -> dict[str, Any]:
        """What a model's manifest records: name, parameters and the formula in words."""
        return {"name": self.name, "params": dict(self.params), "formula": FORMULAS[self.name]}


def _paper(s: Samples, th_b, th_t, s2: Samples, *, c: float = DEFAULT_C):  # noqa: ANN001
    # The paper's reward is a function of (s, a) only: it ignores s' and the angle.
    return paper_agent_rewards(s.biceps_effort, s.triceps_effort, th_b, th_t, c=c)


#: Whose weights the clinical reward decomposes (``models.objective.clinical_reward_weights``),
#: and its metrics.
CLINICAL_PRESET = "balanced before ADR 0030"
CLINICAL_METRICS = (
    "effort_mean",
    "path_per_min",
    "unintended_motion",
    "effort_without_motion",
    "low_drive_motion",
)


#: Objective metrics the per-transition reward stands in for with one of its own terms:
#: the angle travelled in completed movements is, per transition, the angle travelled.
_PER_TRANSITION = {"excursion_per_min": "path_per_min"}


def clinical_params() -> dict[str, Any]:
    """Weights, reference centres and scales of the clinical reward (from the objective's defaults).

    The objective standardises most amounts on ``log(1 + m)`` (``models.objective``); a
    per-transition reward is linear in each term, so each log-scaled reference is
    linearised at its centre: ``centre = exp(c) - 1`` and ``scale = s * exp(c)`` (the
    first-order change of ``log(1 + m)`` there), so a transition's reward moves the way
    its episode's score does near the reference patient.
    """
    from models.objective import clinical_reward_weights, log_scaled, reference
    from models.outcomes import ONSET_SPEED_DEG_S

    preset = clinical_reward_weights()
    weights = dict.fromkeys(CLINICAL_METRICS, 0.0)
    source = {m: m for m in CLINICAL_METRICS}  # whose reference scales each term uses
    for m, w in preset.items():
        term = _PER_TRANSITION.get(m, m)
        if term not in weights:  # the shipped preset changed: the reward must be extended
            raise ValueError(f"the clinical reward has no per-transition form of {m!r}")
        if weights[term] and source[term] != m:
            raise ValueError(f"two weighted metrics stand for the reward's term {term!r}")
        weights[term] += float(w)
        source[term] = m
    ref = reference()
    centres: dict[str, float] = {}
    scales: dict[str, float] = {}
    for term in CLINICAL_METRICS:
        m = source[term]
        c, sc = float(ref[m]["centre"]), float(ref[m]["scale"])
        if log_scaled(m):
            c, sc = math.expm1(c), sc * math.exp(c)
        centres[term], scales[term] = c, sc
    if scales["unintended_motion"] < 1e-3:  # a reference population that barely had any
        scales["unintended_motion"] = scales["path_per_min"]
    return {
        "preset": CLINICAL_PRESET,
        "weights": weights,
        "centres": centres,
        "scales": scales,
        "linearised_from_log": sorted(t for t in CLINICAL_METRICS if log_scaled(source[t])),
        "per_transition_terms": dict(_PER_TRANSITION),
        "reference_of": source,
        "onset_speed_deg_s": float(ONSET_SPEED_DEG_S),
    }


def clinical_terms(s: Samples, s2: Samples, *, onset_speed_deg_s: float) -> dict[str, np.ndarray]:
    """Per-transition raw values of the clinical metrics (before centring and scaling)."""
    from models.outcomes import undriven_steps  # loaded with the outcomes, as in clinical_params

    if s.time_s is None or s2.time_s is None:
        raise ValueError("the clinical reward needs the samples' time_s")
    if (
        s.biceps_rest is None
        or s.triceps_rest is None
        or s.biceps_high is None
        or s.triceps_high is None
        or s.biceps_low is None
        or s.triceps_low is None
    ):
        raise ValueError(
            "the clinical reward needs the resting bands and low-drive flags of the source samples"
        )
    dt = np.asarray(s2.time_s, np.float64) - np.asarray(s.time_s, np.float64)
    if np.any(dt <= 0):
        raise ValueError("the clinical reward needs increasing time_s (a step with dt <= 0)")
    d_angle = np.asarray(s2.angle_deg, np.float64) - np.asarray(s.angle_deg, np.float64)
    speed = np.abs(d_angle) / dt
    per_min = 60.0 * speed
    # the muscle that drives the step's direction is not driving (low_drive_motion's rule)
    flexing, extending = undriven_steps(
        d_angle, np.asarray(s.biceps_low, bool), np.asarray(s.triceps_low, bool)
    )
    undriven = flexing | extending
    rest = np.asarray(s.biceps_rest, bool) & np.asarray(s.triceps_rest, bool)
    push = (speed <= onset_speed_deg_s) & (
        np.asarray(s.biceps_high, bool) | np.asarray(s.triceps_high, bool)
    )
    return {
        "effort_b": np.asarray(s.biceps_effort, np.float64),
        "effort_t": np.asarray(s.triceps_effort, np.float64),
        "path_per_min": per_min,
        "unintended_motion": np.where(rest, per_min, 0.0),
        "effort_without_motion": push.astype(np.float64),
        "low_drive_motion": np.where(undriven, per_min, 0.0),
    }


def _clinical(
    s: Samples,
    th_b,  # noqa: ANN001 - the clinical reward depends on the action through s' only
    th_t,  # noqa: ANN001
    s2: Samples,
    *,
    weights: dict[str, float],
    centres: dict[str, float],
    scales: dict[str, float],
    onset_speed_deg_s: float,
    **_recorded: Any,
) -> tuple[np.ndarray, np.ndarray]:
    x = clinical_terms(s, s2, onset_speed_deg_s=onset_speed_deg_s)
    total = sum(weights.values())
    if not total > 0:
        raise ValueError("the clinical reward needs a positive weight")

    def z(name: str, value: np.ndarray, sign: float) -> np.ndarray:
        return sign * weights[name] * (value - centres[name]) / scales[name] / total

    # effort_mean's centre is for E_b + E_t: each agent's share is its effort minus half the centre
    eff_w = weights["effort_mean"] / scales["effort_mean"] / total
    half = 0.5 * centres["effort_mean"]
    r_eff_b = -eff_w * (x["effort_b"] - half)
    r_eff_t = -eff_w * (x["effort_t"] - half)
    motion = (
        z("path_per_min", x["path_per_min"], 1.0)
        + z("unintended_motion", x["unintended_motion"], -1.0)
        + z("effort_without_motion", x["effort_without_motion"], -1.0)
        + z("low_drive_motion", x["low_drive_motion"], -1.0)
    )
    biceps_dominant = x["effort_b"] >= x["effort_t"]
    zero = np.zeros_like(motion)
    return (
        r_eff_b + np.where(biceps_dominant, motion, zero),
        r_eff_t + np.where(biceps_dominant, zero, motion),
    )


#: Registry of reward functions by name: ``fn(s, th_b, th_t, s2, **params) -> (r_b, r_t)``.
REWARDS: dict[str, AgentRewardFn] = {"paper": _paper, "clinical": _clinical}

FORMULAS: dict[str, str] = {
    "paper": "r = exp(-|dE - th_dominant| / c), dE = |E_b - E_t|; dominant agent gets r",
    "clinical": (
        "r = (-w_effort (E_b + E_t - c_effort)/s_effort + w_path (v - c_path)/s_path "
        "- w_unintended (rest * v - c_unintended)/s_unintended - w_push (push - c_push)/s_push "
        "- w_low_drive (low * v - c_low_drive)/s_low_drive) / sum(w); v = |angle' - angle| / dt "
        "in deg/min, rest = both efforts in their resting bands, push = still with an effort "
        "well above rest, low = the muscle driving the step's direction below its low-drive "
        "cut; the mean over an episode is its "
        "balanced objective score before clipping"
    ),
}
