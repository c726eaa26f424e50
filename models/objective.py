"""The clinical objective: one score per episode from its outcome metrics.

``docs/design/outcomes.md`` ("The objective"): a weighted sum of standardised outcome
metrics, signs as each metric's direction says, so that a higher score is always
better for the patient::

    x_i     = m_i for the metrics of linear_scale() and SPARC, else log(1 + m_i)
    z_i     = clip((x_i - centre_i) / scale_i, -c_i, c_i)     fixed reference; c_i = Z_CLIP,
                                                              Z_CLIP_LINEAR on linear_scale()
    score   = sum_i w_i * sign_i * z_i / sum_i w_i                  sign_i = +1 "higher", -1 "lower"

* **The balanced terms on their own scale, the rest on a log scale.**  Effort,
  motion, shares and counts are non-negative and right-skewed across patients;
  on ``log(1 + m)`` a ratio counts the same at any level.  But what a pair costs
  a patient is a difference, not a ratio: ten effort units more are as bad at 100
  as at 50, and the log scale had halved them for the patients who spend the
  most.  The metrics of ``linear_scale()`` (``objective_defaults.json``: effort,
  path and low-drive motion, three of the ``balanced`` preset's four) are standardised
  as they are, with a wide clip
  (``Z_CLIP_LINEAR``); chosen on the training population against the log scale
  (ADR 0030, ``docs/benchmarks.md``).  The other presets' metrics stay on the
  log scale.
* **Fixed reference scales.**  ``centre_i`` and ``scale_i`` (median and a robust
  spread of the per-episode values) were measured once on a *training* population
  of simulated patients (``bench/choose_objective.py``; the seeds are stored with
  them in ``objective_defaults.json``) and never on the patient's own data: a
  patient's scores do not move when an episode is added.
* **A metric that cannot be computed** (no completed movement: no excursion,
  no effort to move, no onset) counts as the worst standardised value
  (``-Z_CLIP`` in the good direction): a pair the person could not move with is a
  bad pair, not an average one.  ``fighting_share`` and ``interaction_force`` exist
  only for logs with annotations or pressure sensors (``SENSOR_METRICS``); where they
  are missing they contribute nothing (the weights of the others stand), where present
  they enter every objective with the fixed ``sensor_weights()`` (relative to the
  objective's own weights, which sum to 1): the patient's own sensors outrank a proxy.
* **Ratings** (1..5, "did it do what you wanted?") are blended in as one more
  standardised term, ``z = (rating - 3) / RATING_SCALE``, with weight
  ``rating_weight`` (share of the total weight): an episode's own ratings and the
  ratings of its pair as a whole are averaged into the episode's term.  Episodes
  without ratings get no rating term (their other weights stand).
* **Presets** ``balanced`` (default; its weights were chosen with the validation
  harness on the training population and confirmed on a held-out one, see
  ``docs/benchmarks.md``), ``least_effort``, ``least_unintended_motion`` and
  ``largest_range``; a clinician may set custom weights per patient and task,
  each from 0 to ``WEIGHT_MAX``, kept normalised to sum to 1 (weights are relative).

Pure numpy; nothing here imports ``backend``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from models.outcomes import METRICS

Z_CLIP = 3.0
#: The clip of the metrics on their own (linear) scale (``linear_scale()``): wide, so that
#: the motion and effort a pair costs count in full (the ground truth is linear in them),
#: while an absurd reading (a glitch of the angle sensor) cannot outweigh everything else.
Z_CLIP_LINEAR = 10.0
RATING_SCALE = 1.0
DEFAULT_RATING_WEIGHT = 0.25
DEFAULT_PRESET = "balanced"
#: Floor of the surrogate's ``delta`` (score units): "as good as the best" never means
#: closer than this, so a flat response keeps a meaningful tolerance (the validation
#: harness tunes it; ``models.surrogate.assess(min_delta=...)``).
MIN_DELTA = 0.05
#: The largest weight a metric may have (weights are relative: they are normalised to sum
#: to 1, so the bound only keeps numbers sane; 1000:1 is far past any clinical use).
WEIGHT_MAX = 1000.0

_DIRECTION = {m.name: (1.0 if m.direction == "higher" else -1.0) for m in METRICS}
#: Metrics that may be standardised on ``log(1 + m)``: all but SPARC (negative by definition).
_LOG_CANDIDATES = frozenset(_DIRECTION) - {"sparc"}


def linear_scale() -> frozenset[str]:
    """Metrics standardised on their own scale, not on ``log(1 + m)`` (chosen with the
    reference scales on the training population, ``objective_defaults.json``)."""
    return frozenset(defaults().get("linear_scale", ()))


def _linear(linear: frozenset[str] | None) -> frozenset[str]:
    return linear_scale() if linear is None else linear


def log_scaled(name: str, linear: frozenset[str] | None = None) -> bool:
    """Whether a metric is standardised on ``log(1 + m)`` (``linear``: the metrics on their
    own scale; the shipped ``linear_scale()`` by default)."""
    return name in _LOG_CANDIDATES and name not in _linear(linear)


def clip_of(name: str, linear: frozenset[str] | None = None) -> float:
    """The bound of a metric's standardised value: ``Z_CLIP``, or ``Z_CLIP_LINEAR`` for a
    metric on its own scale."""
    return Z_CLIP_LINEAR if name in _linear(linear) else Z_CLIP


def transformed(name: str, value: float, linear: frozenset[str] | None = None) -> float:
    """The value a metric is standardised on (``log(1 + m)`` where ``log_scaled``)."""
    return math.log1p(max(value, 0.0)) if log_scaled(name, linear) else value


#: Measures only logs with pressure sensors or annotations carry (``models.outcomes``):
#: skipped where missing, and added to every objective with ``sensor_weights()`` where
#: present, so a patient's own sensors enter beside (and outrank) the proxies.
SENSOR_METRICS = ("fighting_share", "interaction_force")
#: Metrics whose absence means "could not move" (scored worst); the others are skipped.
_MISSING_IS_WORST = frozenset(_DIRECTION) - set(SENSOR_METRICS)

_DEFAULTS_FILE = Path(__file__).with_name("objective_defaults.json")


class ObjectiveError(ValueError):
    """An objective that cannot be used (unknown preset or metric, bad weight)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@cache
def defaults() -> dict[str, Any]:
    """The shipped reference scales and preset weights (``objective_defaults.json``)."""
    with _DEFAULTS_FILE.open(encoding="utf-8") as fh:
        return json.load(fh)


def presets() -> dict[str, dict[str, float]]:
    """Preset name -> weights over metric names."""
    return {k: dict(v) for k, v in defaults()["presets"].items()}


def clinical_reward_weights() -> dict[str, float]:
    """The weights the MQF's per-transition clinical reward decomposes (``models.rewards``;
    ``objective_defaults.json``, ``clinical_reward``): the ``balanced`` weights of before
    ADR 0030.  Today's ``balanced`` weighs motion so much that per transition the reward's
    gains were too uncertain for the guard to back any change (ADR 0030); the guard still
    offers a change only where this objective's score backs it too (ADR 0029)."""
    return {k: float(v) for k, v in defaults()["clinical_reward"].items()}


def sensor_weights() -> dict[str, float]:
    """Weight of each sensor measure (``SENSOR_METRICS``) relative to the objective's own
    weights (which sum to 1), for episodes whose logs carry it (``objective_defaults.json``)."""
    return {k: float(v) for k, v in defaults().get("sensor_weights", {}).items()}


def reference() -> dict[str, dict[str, float]]:
    """Metric name -> ``{"centre", "scale"}`` (fixed; from the training population)."""
    return {k: dict(v) for k, v in defaults()["reference"].items()}


@dataclass(frozen=True)
class Objective:
    """What "better for the patient" means for one patient and task."""

    preset: str = DEFAULT_PRESET
    weights: Mapping[str, float] = field(default_factory=dict)
    rating_weight: float = DEFAULT_RATING_WEIGHT
    reference: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    #: Sensor measures added where an episode carries them (not already in ``weights``).
    sensors: Mapping[str, float] = field(default_factory=dict)
    #: Metrics standardised on their own scale (the others on ``log(1 + m)``).
    linear: frozenset[str] = field(default_factory=linear_scale)

    @classmethod
    def make(
        cls,
        preset: str | None = None,
        weights: Mapping[str, float] | None = None,
        rating_weight: float | None = None,
    ) -> Objective:
        """A validated objective: a preset, or custom ``weights`` (which win), and the
        fixed reference scales."""
        name = preset or DEFAULT_PRESET
        table = presets()
        if weights:
            chosen = {str(k): float(v) for k, v in weights.items()}
            name = preset or "custom"
        elif name in table:
            chosen = table[name]
        else:
            raise ObjectiveError(
                f"unknown preset {name!r}; use one of {', '.join(sorted(table))} "
                "or give custom weights",
                "preset",
            )
        for k, v in chosen.items():
            if k not in _DIRECTION:
                raise ObjectiveError(
                    f"unknown metric {k!r} in weights; known: {', '.join(sorted(_DIRECTION))}",
                    f"weights.{k}",
                )
            if not (math.isfinite(v) and 0 <= v <= WEIGHT_MAX):
                raise ObjectiveError(
                    f"weight of {k} must be a number from 0 to {WEIGHT_MAX:g}, got {v!r}",
                    f"weights.{k}",
                )
        total = math.fsum(chosen.values())
        if total <= 0:
            raise ObjectiveError("at least one weight must be positive", "weights")
        chosen = {k: v / total for k, v in chosen.items()}  # relative weights, summing to 1
        rw = DEFAULT_RATING_WEIGHT if rating_weight is None else float(rating_weight)
        if not (math.isfinite(rw) and 0.0 <= rw < 1.0):
            raise ObjectiveError("rating_weight must be in [0, 1)", "rating_weight")
        kept = {k: v for k, v in chosen.items() if v > 0}
        sensors = {k: v for k, v in sensor_weights().items() if k not in kept and v > 0}
        return cls(name, kept, rw, reference(), sensors)

    def as_dict(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "weights": dict(self.weights),
            "rating_weight": self.rating_weight,
            "sensor_weights": dict(self.sensors),
            "reference": {
                k: dict(v)
                for k, v in self.reference.items()
                if k in self.weights or k in self.sensors
            },
            "definition": (
                "score = sum of weight x standardised metric (sign: higher is better), "
                "divided by the total weight; metrics standardised with fixed reference "
                f"scales on log(1 + m), clipped to +-{Z_CLIP:g}"
                + (
                    ", except "
                    + ", ".join(sorted(k for k in self._all_weights() if k in self.linear))
                    + f" on their own scale, clipped to +-{Z_CLIP_LINEAR:g}"
                    if any(k in self.linear for k in self._all_weights())
                    else ""
                )
                + "; a metric that cannot be computed (no completed movement) counts as "
                "the worst value"
                + (
                    "; where an episode's log carries them, the patient's own sensors "
                    "enter too: "
                    + ", ".join(f"{k} (weight {v:g})" for k, v in self.sensors.items())
                    if self.sensors
                    else ""
                )
            ),
        }

    def _all_weights(self) -> dict[str, float]:
        return {**self.weights, **self.sensors}

    def standardised(self, metrics: Mapping[str, float | None]) -> dict[str, float | None]:
        """``sign * z`` per weighted metric and sensor measure (higher is better); None where
        skipped (a sensor measure the episode's log does not carry)."""
        out: dict[str, float | None] = {}
        for name in self._all_weights():
            value = metrics.get(name)
            ref = self.reference.get(name)
            if value is None or ref is None or not math.isfinite(float(value)):
                out[name] = -clip_of(name, self.linear) if name in _MISSING_IS_WORST else None
                continue
            z = (transformed(name, float(value), self.linear) - ref["centre"]) / ref["scale"]
            clip = clip_of(name, self.linear)
            out[name] = _DIRECTION[name] * min(max(z, -clip), clip)
        return out

    def score(self, metrics: Mapping[str, float | None], ratings: Sequence[float] = ()) -> float:
        """One episode's score (higher is better; 0 is the reference population's middle)."""
        terms = self.standardised(metrics)
        weights = self._all_weights()
        num = 0.0
        den = 0.0
        for name, z in terms.items():
            if z is None:
                continue
            num += weights[name] * z
            den += weights[name]
        base = num / den if den > 0 else 0.0
        if ratings and self.rating_weight > 0:
            r = float(np.mean([float(x) for x in ratings]))
            rz = min(max((r - 3.0) / RATING_SCALE, -Z_CLIP), Z_CLIP)
            return (1.0 - self.rating_weight) * base + self.rating_weight * rz
        return base

    def scores(
        self,
        metrics: Sequence[Mapping[str, float | None]],
        ratings: Sequence[Sequence[float]] | None = None,
    ) -> np.ndarray:
        """Scores of many episodes (``ratings[i]``: the ratings that apply to episode i)."""
        rs = ratings if ratings is not None else [()] * len(metrics)
        return np.array([self.score(m, r) for m, r in zip(metrics, rs, strict=True)])
