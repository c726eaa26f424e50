"""The typed reading of a stored task recommendation: :class:`Recommendation` with its
:class:`Support` and :class:`Alternative` (computed by :mod:`models.q_readout`).

No torch here: the web process reads recommendations without loading the learning core.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

_T = TypeVar("_T")


def _known(cls: type[_T], d: Mapping[str, Any], **given: Any) -> _T:
    """``cls`` from the keys of ``d`` it has fields for (a new field needs no code here)."""
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    return cls(**{k: v for k, v in d.items() if k in names and k not in given}, **given)


@dataclass(frozen=True, kw_only=True)
class Support:
    """How much recorded data backs a pair: the nearest recorded pair and its episodes."""

    nearest_recorded: list[float] | None = None
    distance: float | None = None
    episodes_at_nearest: int | None = None
    never_recorded: bool = False

    @property
    def episodes_there(self) -> int:
        """Episodes recorded at the pair itself (0 when it was never recorded)."""
        return 0 if self.never_recorded else int(self.episodes_at_nearest or 0)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Support:
        return _known(cls, d)


@dataclass(frozen=True, kw_only=True)
class Alternative:
    """A good pair away from the recommended one (and from the other alternatives)."""

    biceps_threshold: float
    triceps_threshold: float
    value: float | None = None
    score: dict[str, float] | None = None  # value with its 95% interval {mean, ci_low, ci_high}
    support: Support | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Alternative:
        sup = d.get("support")
        return _known(cls, d, support=Support.from_dict(sup) if sup is not None else None)


@dataclass(frozen=True, kw_only=True)
class Recommendation:
    """One task's static recommendation, with its support, alternatives and the model's evaluation.

    Read from a manifest with :meth:`from_stored`; a field added here is read
    from the stored dict by name.
    """

    task: str
    biceps_threshold: float
    triceps_threshold: float
    value: float | None = None
    confidence: float | None = None
    support: Support = field(default_factory=Support)
    alternatives: list[Alternative] = field(default_factory=list)
    value_definition: str | None = None
    confidence_definition: str | None = None
    evaluation: dict[str, Any] = field(default_factory=dict)
    # The estimate over the clinical objective (``backend.recommendations``); absent (the
    # defaults) in a legacy model's stored recommendation, which the MQF's Q chose.
    estimator: str = "mqf"  # "surrogate": the pair surrogate; "mqf": the model's Q (legacy)
    objective: dict[str, Any] | None = None  # preset, weights, rating_weight
    score: dict[str, float] | None = None  # expected score of the pair {mean, ci_low, ci_high}
    p_best: float | None = None
    delta: float | None = None
    flags: list[str] = field(default_factory=list)  # "flat" / "edge" / "thin"
    messages: list[str] = field(default_factory=list)  # the flags in plain words
    gap: dict[str, float] | None = None  # to the runner-up {mean, ci_low, ci_high}
    runner_up: list[float] | None = None
    predicted: dict[str, Any] | None = None  # outcome metrics expected at the pair
    current: dict[str, Any] | None = None  # the same at the pair last applied
    fqe: dict[str, Any] | None = None  # fitted Q evaluation of the newest model, beside it
    n_episodes: int | None = None
    method: str | None = None  # what was estimated, from what, what the confidence means
    # {"status": "confirmed" | "to_confirm", "episodes", "needed", "message", "best_recorded"}
    confirmation: dict[str, Any] | None = None

    @property
    def pair(self) -> tuple[float, float]:
        return (self.biceps_threshold, self.triceps_threshold)

    @property
    def definitions(self) -> dict[str, str | None]:
        return {"value": self.value_definition, "confidence": self.confidence_definition}

    @classmethod
    def from_stored(
        cls, task: str, rec: Mapping[str, Any], evaluation: Mapping[str, Any] | None = None
    ) -> Recommendation:
        """From a manifest's ``recommendations[task]`` and its ``evaluation``."""
        return _known(
            cls,
            rec,
            task=task,
            support=Support.from_dict(rec.get("support") or {}),
            alternatives=[Alternative.from_dict(a) for a in rec.get("alternatives", [])],
            evaluation=dict(evaluation or {}),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able form (what ``--json`` prints), with the derived fields."""
        out = dataclasses.asdict(self)
        out["support"]["episodes_there"] = self.support.episodes_there
        out["definitions"] = self.definitions
        return out


def support_of(pair: Sequence[float], counts: Mapping[tuple[float, float], int]) -> dict[str, Any]:
    """What the data say at ``pair``: the nearest recorded pair (Euclidean, threshold units),
    its distance, the episodes recorded there, and whether ``pair`` itself was never recorded.

    ``counts``: episodes per recorded ``(biceps, triceps)`` pair (at least one).
    """
    recorded = sorted(counts)
    d = [math.hypot(pair[0] - p[0], pair[1] - p[1]) for p in recorded]
    j = min(range(len(d)), key=d.__getitem__)
    near = recorded[j]
    return {
        "nearest_recorded": [float(near[0]), float(near[1])],
        "distance": float(d[j]),
        "episodes_at_nearest": int(counts[near]),
        "never_recorded": bool(d[j] > 1e-9),
    }
