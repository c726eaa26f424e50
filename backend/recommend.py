"""The one recommendation estimator: the clinical objective, the pair surrogate, the answer.

``docs/design/outcomes.md`` ("The objective", "The value of a static pair",
"Uncertainty that means something"). A recommendation is computed from the data
as it is now, never read off a model's Q:

1. every trainable episode of the task gets its outcome metrics
   (:func:`episode_outcomes`) and one score from the patient's objective for the
   task (:func:`objective_of`, ``models.objective``), ratings blended in;
2. a Gaussian process over (biceps, triceps) is fitted to those scores and
   assessed over the recorded lattice extended to the objective's bounds
   (``models.surrogate.fit_surrogate`` / ``assess``): :func:`estimate`;
3. :func:`recommendations` turns the assessment into the answer the API, the
   CLI and the training job store and show (``models.recommend.Recommendation``).

Proposals' ``best_so_far`` calls :func:`estimate` too, so one page never shows
two answers. Assessments are cached in-process by what they are computed from
(the episodes' pairs and scores, which carry the data, the ratings and the
objective, plus the bounds and the seed).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend import services
from backend.db import AppliedSetting, Episode, Model, ObjectiveSetting, Patient, SessionRecord
from backend.errors import ApiError
from backend.jobs import registry
from backend.lru import LRU
from backend.outcomes import StoredOutcome, episode_outcomes_of
from models.objective import (
    MIN_DELTA,
    Objective,
    ObjectiveError,
    presets,
)
from models.outcomes import interval, metric_registry, pair_outcomes
from models.recommendation import support_of

if TYPE_CHECKING:  # models.surrogate imports torch: the web process loads it on first use
    from models.surrogate import Assessment, Bounds, PairEstimate

#: Threshold bounds when neither the request nor the stored objective gives any
#: (the design's default range of proposals; recorded pairs outside it still count).
DEFAULT_BOUNDS = {"biceps": [10, 65], "triceps": [10, 65]}
ALTERNATIVES = 3  # alternative pairs reported
ALTERNATIVE_MIN_DISTANCE = 5.0  # threshold units (Euclidean) between reported pairs
#: The metrics the card compares against the current setting.
CARD_METRICS = ("effort_mean", "unintended_motion", "range_deg")
_CACHE_MAX = 64


# --------------------------------------------------------------------------- outcomes


EpisodeOutcome = StoredOutcome  # one episode's stored outcome metrics and its ratings


def pair_of(o: Any) -> tuple[float, float]:  # noqa: ANN401 - an EpisodeOutcome / StoredOutcome
    """The (biceps, triceps) thresholds an episode was recorded at."""
    return (float(o.biceps_threshold), float(o.triceps_threshold))


def _pair_counts(outs: Sequence[Any]) -> dict[tuple[float, float], int]:
    counts: dict[tuple[float, float], int] = {}
    for o in outs:
        counts[pair_of(o)] = counts.get(pair_of(o), 0) + 1
    return counts


_ESTIMATES: LRU[Assessment] = LRU(_CACHE_MAX)


def episode_outcomes(patient: Patient, task: str, *, db: Session) -> list[EpisodeOutcome]:
    """Stored outcomes of the task's trainable episodes, with the ratings that apply to each."""
    return episode_outcomes_of(patient, task, db=db, trainable_only=True)


# --------------------------------------------------------------------------- objective


def _stored_objective(patient: Patient, task: str, *, db: Session) -> ObjectiveSetting | None:
    return db.scalar(
        select(ObjectiveSetting).where(
            ObjectiveSetting.patient_id == patient.id, ObjectiveSetting.task == task
        )
    )


def _objective_from_row(row: ObjectiveSetting) -> Objective:
    preset = None if row.preset == "custom" else row.preset
    return Objective.make(preset=preset, weights=row.weights, rating_weight=row.rating_weight)


def objective_of(
    patient: Patient, task: str, *, db: Session
) -> tuple[Objective, dict[str, list[int]] | None]:
    """The patient's objective for ``task`` and its threshold bounds (None: the defaults)."""
    row = _stored_objective(patient, task, db=db)
    if row is None:
        return Objective.make(), None
    return _objective_from_row(row), row.bounds


def check_bounds(value: Any) -> dict[str, list[int]]:  # noqa: ANN401
    """``{"biceps": [lo, hi], "triceps": [lo, hi]}`` as integers in 0..100 with lo < hi;
    a 422 naming the bound otherwise."""
    if not isinstance(value, Mapping):
        raise ApiError(
            422,
            "invalid",
            'bounds must be {"biceps": [lo, hi], "triceps": [lo, hi]}',
            column="bounds",
        )
    unknown = sorted(set(value) - {"biceps", "triceps"})
    if unknown:
        raise ApiError(
            422,
            "invalid",
            f"unknown muscle {unknown[0]!r} in bounds",
            column=f"bounds.{unknown[0]}",
        )
    out: dict[str, list[int]] = {}
    for muscle in ("biceps", "triceps"):
        col = f"bounds.{muscle}"
        pair = value.get(muscle)
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise ApiError(422, "invalid", f"bounds for {muscle} must be [lo, hi]", column=col)
        nums = []
        for v in pair:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ApiError(
                    422,
                    "invalid",
                    f"bounds for {muscle} must be numbers, got {list(pair)}",
                    column=col,
                )
            if float(v) != int(v):
                raise ApiError(
                    422,
                    "invalid",
                    f"bounds for {muscle} must be integers, got {list(pair)}",
                    column=col,
                )
            nums.append(int(v))
        lo, hi = nums
        if not (0 <= lo <= 100 and 0 <= hi <= 100):
            raise ApiError(
                422,
                "invalid",
                f"bounds for {muscle} must lie within 0..100 (device units), got {[lo, hi]}",
                column=col,
            )
        if lo >= hi:
            raise ApiError(
                422,
                "invalid",
                f"bounds for {muscle}: lo must be below hi, got {[lo, hi]}",
                column=col,
            )
        out[muscle] = [lo, hi]
    return out


def set_objective(
    patient: Patient,
    task: str,
    *,
    db: Session,
    preset: str | None = None,
    weights: Mapping[str, float] | None = None,
    rating_weight: float | None = None,
    bounds: Mapping[str, Any] | None = None,
    updated_by: str | None = None,
) -> ObjectiveSetting:
    """Store the objective of ``task`` (replacing any); a 422 naming the field and nothing
    stored for an unknown preset or metric, a negative weight or bad bounds."""
    try:
        objective = Objective.make(preset=preset, weights=weights, rating_weight=rating_weight)
    except ObjectiveError as exc:
        raise ApiError(422, "invalid", str(exc), column=exc.field) from exc
    checked = check_bounds(bounds) if bounds is not None else None
    row = _stored_objective(patient, task, db=db)
    if row is None:
        row = ObjectiveSetting(patient_id=patient.id, task=task)
        db.add(row)
    row.preset = objective.preset
    row.weights = dict(objective.weights) if weights else None
    row.rating_weight = rating_weight
    row.bounds = checked
    row.updated_by = updated_by
    row.updated_at = dt.datetime.now(dt.UTC)
    db.flush()
    return row


def objective_answer(patient: Patient, task: str, *, db: Session) -> dict[str, Any]:
    """What ``GET .../objective`` answers: the stored objective or the default, the presets
    and the metrics they weigh."""
    row = _stored_objective(patient, task, db=db)
    objective = _objective_from_row(row) if row is not None else Objective.make()
    return {
        "task": task,
        "stored": row is not None,
        **objective.as_dict(),
        "bounds": row.bounds if row is not None else None,
        "default_bounds": DEFAULT_BOUNDS,
        "updated_at": row.updated_at if row is not None else None,
        "updated_by": row.updated_by if row is not None else None,
        "presets": presets(),
        "metrics": metric_registry(),
    }


# --------------------------------------------------------------------------- estimate


def _scored(
    patient: Patient, task: str, *, db: Session, objective: Objective | None = None
) -> tuple[list[EpisodeOutcome], np.ndarray]:
    """The task's trainable episodes' stored outcomes and their scores by ``objective``
    (default: the patient's for the task), ratings blended in."""
    if objective is None:
        objective, _ = objective_of(patient, task, db=db)
    outs = episode_outcomes(patient, task, db=db)
    scores = objective.scores([o.metrics for o in outs], [o.ratings for o in outs])
    return outs, np.asarray(scores, dtype=float).reshape(-1)


def scored_episodes(
    patient: Patient, task: str, *, db: Session, objective: Objective | None = None
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """``(pairs [n, 2], scores [n], episode_ids)`` of the task's trainable episodes, each
    scored by ``objective`` (default: the patient's for the task), ratings blended in."""
    outs, scores = _scored(patient, task, db=db, objective=objective)
    pairs = np.array([pair_of(o) for o in outs], dtype=float).reshape(-1, 2)
    return pairs, scores, [o.episode_id for o in outs]


def objective_summary(objective: Objective) -> dict[str, Any]:
    """Which objective scored: its preset, weights and rating weight (as answers show it)."""
    return {
        "preset": objective.preset,
        "weights": dict(objective.weights),
        "rating_weight": objective.rating_weight,
    }


def outcomes_with_scores(patient: Patient, task: str, *, db: Session) -> dict[str, Any]:
    """The outcomes answer (``backend.outcomes.outcomes_answer``) with each pair's score
    under the patient's objective for the task: what ``GET .../outcomes`` and
    ``exotune outcomes`` answer."""
    from backend.outcomes import outcomes_answer

    objective, _ = objective_of(patient, task, db=db)
    scores = pair_scores(patient, task, db=db, objective=objective)
    return outcomes_answer(
        patient, task, db=db, scores=scores, objective=objective_summary(objective)
    )


def pair_scores(
    patient: Patient, task: str, *, db: Session, objective: Objective | None = None
) -> dict[tuple[float, float, float | None, float | None], dict[str, float | None]]:
    """Per recorded pair and gains: the mean score of its trainable episodes under the
    patient's objective for the task (or ``objective``), with its 95% t-interval.

    The episodes' scores as the recommendation's estimator receives them, averaged per
    pair as recorded (the estimator then smooths them across pairs): what the evidence
    heatmap shows by default. Pairs with no trainable episode are absent.
    """
    outs, scores = _scored(patient, task, db=db, objective=objective)
    groups: dict[tuple[float, float, float | None, float | None], list[float]] = {}
    for o, s in zip(outs, scores, strict=True):
        key = (o.biceps_threshold, o.triceps_threshold, o.biceps_gain, o.triceps_gain)
        groups.setdefault(key, []).append(float(s))
    return {key: interval(values) for key, values in groups.items()}


def _fit_bounds(clinical: Bounds, pairs: np.ndarray) -> Bounds:
    """The clinician's bounds widened to every recorded pair (recorded data always counts)."""
    from models.surrogate import Bounds

    if len(pairs) == 0:
        return clinical
    lo = np.floor(pairs.min(axis=0)).astype(int)
    hi = np.ceil(pairs.max(axis=0)).astype(int)
    b = clinical.as_array().astype(int)
    out = []
    for j in range(2):
        lo_j, hi_j = min(int(b[j, 0]), int(lo[j])), max(int(b[j, 1]), int(hi[j]))
        out.append((max(0, lo_j), min(100, max(hi_j, lo_j + 1))))
    return Bounds(biceps=out[0], triceps=out[1])


def estimate(
    patient: Patient,
    task: str,
    *,
    db: Session,
    objective: Objective | None = None,
    bounds: Any = None,  # noqa: ANN401
    seed: int = 0,
) -> Assessment:
    """The value of holding each pair, the recommended pair and its uncertainty, for ``task``.

    ``objective`` / ``bounds`` default to the patient's stored ones (bounds: else
    ``DEFAULT_BOUNDS``). The recommendation is a pair inside the bounds and
    inside the recorded range. A 422 (column ``task``) when the task has no
    trainable episodes, (column ``bounds``) when no candidate pair is left.
    """
    from models.surrogate import Bounds, assess, fit_surrogate, recorded_lattice

    stored_objective, stored_bounds = objective_of(patient, task, db=db)
    objective = objective or stored_objective
    try:
        clinical = Bounds.parse(bounds if bounds is not None else stored_bounds or DEFAULT_BOUNDS)
    except ValueError as exc:
        raise ApiError(422, "invalid", str(exc), column="bounds") from exc
    pairs, scores, _ids = scored_episodes(patient, task, db=db, objective=objective)
    if len(scores) == 0:
        raise ApiError(
            422,
            "no_data",
            f"patient {patient.code} has no usable episodes of task {task!r}: record some first",
            column="task",
        )
    fit_bounds = _fit_bounds(clinical, pairs)
    key = hashlib.sha256(
        b"|".join(
            [
                pairs.astype(np.float64).tobytes(),
                scores.astype(np.float64).tobytes(),
                repr((clinical.as_dict(), fit_bounds.as_dict(), int(seed), MIN_DELTA)).encode(),
            ]
        )
    ).hexdigest()
    cached = _ESTIMATES.get(key)
    if cached is not None:
        return cached
    surrogate = fit_surrogate(pairs, scores, fit_bounds)
    lattice = recorded_lattice(surrogate, to_bounds=True)
    inside = clinical.contains(lattice)
    lo, hi = pairs.min(axis=0), pairs.max(axis=0)
    usable = inside & np.all((lattice >= lo) & (lattice <= hi), axis=1)
    if not np.any(usable):
        raise ApiError(
            422,
            "invalid",
            f"no recorded pair of task {task!r} lies inside the bounds biceps "
            f"{list(clinical.biceps)}, triceps {list(clinical.triceps)}: widen the bounds "
            "or record inside them",
            column="bounds",
        )
    result = assess(surrogate, lattice[inside], min_delta=MIN_DELTA, seed=seed)
    _ESTIMATES.put(key, result)
    return result


# --------------------------------------------------------------------------- the answer


def _alternatives(
    a: Assessment, bounds_ok: list[PairEstimate], counts: Mapping[tuple[float, float], int]
) -> list[dict[str, Any]]:
    chosen = [a.recommended]
    out: list[dict[str, Any]] = []
    for p in sorted(bounds_ok, key=lambda p: -p.mean):
        if len(out) >= ALTERNATIVES:
            break
        cand = (p.biceps_threshold, p.triceps_threshold)
        if all(
            math.hypot(cand[0] - c[0], cand[1] - c[1]) >= ALTERNATIVE_MIN_DISTANCE - 1e-9
            for c in chosen
        ):
            chosen.append(cand)
            out.append(
                {
                    "biceps_threshold": float(cand[0]),
                    "triceps_threshold": float(cand[1]),
                    "value": p.mean,
                    "p_within_delta": p.p_within_delta,
                    "support": support_of(cand, counts),
                }
            )
    return out


def _pair_outcomes_at(
    pair: Sequence[float], outs: Sequence[EpisodeOutcome], counts: Mapping[tuple[float, float], int]
) -> dict[str, Any]:
    """The outcome metrics recorded at ``pair`` (or, labelled, at the nearest recorded pair)."""
    sup = support_of(pair, counts)
    near = tuple(sup["nearest_recorded"])
    episodes = [o for o in outs if pair_of(o) == near]
    metrics = pair_outcomes(
        [{"metrics": o.metrics, "flexion": o.flexion, "extension": o.extension} for o in episodes]
    )
    recorded = not sup["never_recorded"]
    return {
        "biceps_threshold": float(pair[0]),
        "triceps_threshold": float(pair[1]),
        "source": "recorded" if recorded else "nearest_recorded",
        "label": (
            f"measured in {len(episodes)} episode{'s' if len(episodes) != 1 else ''} at this pair"
            if recorded
            else f"never recorded: measured at the nearest recorded pair ({near[0]:g}, {near[1]:g}), "
            f"{len(episodes)} episode{'s' if len(episodes) != 1 else ''}"
        ),
        "measured_at": [near[0], near[1]],
        "episodes": len(episodes),
        "metrics": metrics,
    }


def _fqe(model: Model | None, task: str, pair: tuple[int, int]) -> dict[str, Any] | None:
    """FQE's value of ``pair`` and FQE's own best pair, from the model's stored pair values.

    ``model.evaluation["pair_values"][task]``: ``[{"biceps_threshold",
    "triceps_threshold", "mean", "ci_low", "ci_high", ...}]`` (``TrainedModel.pair_values``);
    None for a model without them (legacy: estimator=legacy values no pair on its own).
    FQE values the recorded pairs, so an unrecorded pair is answered by the nearest one.
    """
    stored = (model.evaluation or {}).get("pair_values") if model is not None else None
    rows = stored.get(task) if isinstance(stored, Mapping) else None
    usable = [
        r
        for r in rows or []
        if isinstance(r, Mapping) and isinstance(r.get("mean", r.get("value")), int | float)
    ]
    if model is None or not usable:
        return None

    def value(r: Mapping[str, Any]) -> float:
        return float(r.get("mean", r.get("value")))

    def interval_of(r: Mapping[str, Any]) -> dict[str, float | None]:
        return {"mean": value(r), "ci_low": r.get("ci_low"), "ci_high": r.get("ci_high")}

    best = max(usable, key=value)
    d = [
        math.hypot(float(r["biceps_threshold"]) - pair[0], float(r["triceps_threshold"]) - pair[1])
        for r in usable
    ]
    at = usable[int(np.argmin(d))]
    return {
        "model_id": model.id,
        "value": interval_of(at),
        "value_at": [float(at["biceps_threshold"]), float(at["triceps_threshold"])],
        "best": {
            "biceps_threshold": float(best["biceps_threshold"]),
            "triceps_threshold": float(best["triceps_threshold"]),
            "value": interval_of(best),
        },
        "definition": (
            "fitted Q evaluation of the trained model with the thresholds held at the pair "
            "(the reinforcement-learning estimate of the same quantity, reported beside the "
            "recommendation, not used to choose it)"
        ),
    }


def _newest_model(patient: Patient, task: str, *, db: Session) -> Model | None:
    """The newest model of ``task``, else the newest combined model covering it."""
    models = db.scalars(
        select(Model).where(Model.patient_id == patient.id).order_by(Model.id.desc())
    ).all()
    return next((m for m in models if m.task == task), None) or next(
        (m for m in models if m.task is None and task in (m.tasks or [])), None
    )


def _last_applied(patient: Patient, task: str, *, db: Session) -> AppliedSetting | None:
    return db.scalar(
        select(AppliedSetting)
        .where(AppliedSetting.patient_id == patient.id, AppliedSetting.task == task)
        .order_by(AppliedSetting.created_at.desc(), AppliedSetting.id.desc())
        .limit(1)
    )


def _data_changed_at(
    patient: Patient, task: str, objective_row: ObjectiveSetting | None, *, db: Session
) -> dt.datetime:
    uploaded = db.scalar(
        select(func.max(SessionRecord.created_at))
        .join(Episode, Episode.session_id == SessionRecord.id)
        .where(Episode.patient_id == patient.id, Episode.task == task)
    )
    times = [t for t in (uploaded, objective_row.updated_at if objective_row else None) if t]
    times = [t if t.tzinfo else t.replace(tzinfo=dt.UTC) for t in times]
    return max(times) if times else dt.datetime.now(dt.UTC)


def stored_recommendation(
    patient: Patient, task: str, *, db: Session, seed: int = 0
) -> dict[str, Any]:
    """The estimate as a plain dict of ``models.recommend.Recommendation`` fields
    (what a model stores as what it recommended, and the body of the live answer)."""
    objective, _ = objective_of(patient, task, db=db)
    a = estimate(patient, task, db=db, objective=objective, seed=seed)
    outs = episode_outcomes(patient, task, db=db)
    counts = _pair_counts(outs)
    rec = a.recommended
    n_pairs = len(counts)
    per_pair = "one episode per pair" if a.n_episodes == n_pairs else "repeated pairs"
    method = (
        f"Estimated from {a.n_episodes} recorded episodes at {n_pairs} threshold pairs "
        f"({per_pair}): each episode was scored by the {objective.preset} objective from its "
        "outcome measures (effort, unintended motion, range and the others it weighs), and a "
        "smooth surface over (biceps, triceps) was fitted to the scores, sharing strength "
        "between neighbouring pairs and allowing for how much episodes at one pair vary. "
        f"The recommended pair has the best expected score of holding it for a whole session. "
        f"Confidence is the chance that it is within {a.delta:.3g} score units of the truly "
        "best pair, given the data"
        + (
            f" (held at {a.confidence:.0%}: too few repeated pairs to measure how much "
            "episodes vary)"
            if a.confidence_capped
            else ""
        )
        + ". It is not the chance that the pair is exactly right; several pairs close together "
        "can share one answer."
    )
    estimates = [p for p in a.pairs if p.in_recorded_range]
    return {
        "task": task,
        "biceps_threshold": float(rec[0]),
        "triceps_threshold": float(rec[1]),
        "value": a.score.mean,
        "value_definition": (
            f"expected episode score of holding the pair for a session, {objective.preset} "
            "objective (0: the reference population's middle; higher is better), from a "
            "Gaussian process over the recorded pairs' episodes"
        ),
        "confidence": a.confidence,
        "confidence_definition": (
            f"posterior probability that this pair is within delta = {a.delta:.3g} score units "
            f"of the best candidate pair (p_within_delta); held at or below 60% while fewer than "
            "five repeat episodes measure the episode noise"
        ),
        "support": support_of(rec, counts),
        "alternatives": _alternatives(a, estimates, counts),
        "estimator": "surrogate",
        "objective": objective_summary(objective),
        "score": a.score.as_dict(),
        "p_best": a.p_best,
        "delta": a.delta,
        "flags": list(a.flags),
        "messages": list(a.messages),
        "gap": a.gap.as_dict() if a.gap is not None else None,
        "runner_up": list(a.runner_up) if a.runner_up is not None else None,
        "predicted": _pair_outcomes_at(rec, outs, counts),
        "n_episodes": a.n_episodes,
        "method": method,
    }


def recommendation(
    patient: Patient, task: str, *, db: Session, seed: int = 0
) -> registry.ModelRecommendation:
    """``task``'s recommendation now: the estimate, the pair last applied, the newest model's
    evaluation, FQE values and staleness."""
    body = stored_recommendation(patient, task, db=db, seed=seed)
    outs = episode_outcomes(patient, task, db=db)
    counts = _pair_counts(outs)
    applied = _last_applied(patient, task, db=db)
    current = None
    if applied is not None:
        current = _pair_outcomes_at(
            (applied.biceps_threshold, applied.triceps_threshold), outs, counts
        )
        current["applied_at"] = applied.created_at
    model = _newest_model(patient, task, db=db)
    rec = (int(body["biceps_threshold"]), int(body["triceps_threshold"]))
    body.update(current=current, fqe=_fqe(model, task, rec))
    typed = registry.Recommendation.from_stored(
        task, body, model.evaluation if model is not None else None
    )
    base = {f: getattr(typed, f) for f in registry.RECOMMENDATION_FIELDS}
    return registry.ModelRecommendation(
        **base,
        model_id=model.id if model is not None else None,
        model_scope=model.scope if model is not None else None,
        created_at=_data_changed_at(patient, task, _stored_objective(patient, task, db=db), db=db),
        stale=registry.is_stale(model, db=db) if model is not None else None,
    )


def recommendations(
    patient: Patient, *, db: Session, task: str | None = None
) -> list[registry.ModelRecommendation]:
    """Per task with usable episodes (or just ``task``): :func:`recommendation`."""
    tasks = [task] if task is not None else services.patient_tasks(patient, db=db)
    items = []
    for t in tasks:
        if not episode_outcomes(patient, t, db=db):
            continue
        items.append(recommendation(patient, t, db=db))
    return items
