"""The recommendation answer: a task's one assessment in the words a clinician reads.

:func:`recommendation_body` turns a :class:`TaskAssessment` into the fields of
``models.recommendation.Recommendation`` (what a model stores as what it recommended,
and the body of the live answer); :func:`recommendation` adds the pair last applied, the
newest model's evaluation, FQE and staleness; :func:`recommendations` answers per task.
Every number here is read off the assessment (``pairs``, ``alternatives``,
``runner_up``, ``gap``, ``confidence``), so the card, the heatmap, the proposals'
best so far, the report and the FHIR export agree. The words (the flags' messages, the
definitions, the method) are written here and nowhere else.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend import sessions
from backend.db import EpisodeRow, ModelRow, PatientRow, SessionRow
from backend.outcomes.queries import outcomes_answer
from backend.recommendations.applied import last_applied
from backend.recommendations.assessment import (
    CONFIRM_EPISODES,
    PairScore,
    TaskAssessment,
    assess_task,
)
from backend.recommendations.evidence import Evidence, load_evidence
from backend.recommendations.objective import objective_summary
from backend.training import registry
from models.outcomes import pair_outcomes
from models.recommendation import support_of

#: What the confidence means, the same on the card, in the report and in FHIR. Measured
#: (docs/benchmarks.md, "What the card's confidence says"): about the score it is, if
#: anything, cautious; about the simulator's truth it says nothing.
CONFIDENCE_DEFINITION = (
    "Confidence is the chance, given the episodes recorded so far, that this pair scores as "
    "well as the best pair or within a small margin of it. It says how sure the recordings "
    "are of the score, not whether the score weighs what matters most to this patient."
)


def value_definition(preset: str) -> str:
    return (
        f"the expected score of holding the pair for a whole session, by the {preset} "
        "objective (0 is a typical pair of the reference population; higher is better)"
    )


def messages(a: TaskAssessment) -> list[str]:
    """The assessment's flags in plain words."""
    from models.surrogate import THIN_MIN_EPISODES, UNREPLICATED_CAP  # loaded with the fit

    raw = a.raw
    if raw is None:
        return [str(a.problem)] if a.problem is not None else []
    out: list[str] = []
    if raw.flat:
        out.append(
            f"{a.flat_pairs} pairs are about as good as the best: the choice among them "
            "matters little"
        )
    if raw.edge:
        out.append(
            "the best pair is at the edge of what was recorded: "
            + "; ".join(f"record {e.muscle} {e.side} {e.value}" for e in raw.edge)
        )
    if raw.confidence_capped:
        out.append(
            "too few repeated pairs to measure how much episodes vary: confidence is held at "
            f"{UNREPLICATED_CAP:.0%} until some pairs are recorded again"
        )
    if raw.thin:
        out.append(
            f"fewer than {THIN_MIN_EPISODES} episodes at or next to the best pair: record it "
            "(again) before relying on it"
        )
    return out


def pair_words(pair: Sequence[float]) -> str:
    return f"biceps {pair[0]:g} / triceps {pair[1]:g}"


def limit_messages(a: TaskAssessment) -> list[str]:
    """The recommended pair on a limit of the allowed range, in words."""
    return [
        f"at the {side} {muscle} threshold allowed ({value}): "
        + (
            "lower the limit to look below it"
            if side == "lowest"
            else "raise the limit to look above it"
        )
        for muscle, side, value in a.at_limits
    ]


def confirmation(a: TaskAssessment) -> dict[str, Any]:
    """Whether the recommended pair can be set as it is, or must be recorded first."""
    rec = a.recommended
    best = a.best_recorded
    n = rec.episodes
    if a.confirmed:
        message = f"set {pair_words(rec.pair)}: recorded in {n} episodes"
    else:
        more = CONFIRM_EPISODES - n
        message = (
            f"to confirm: record {pair_words(rec.pair)} "
            + ("twice" if more == 2 else "once more" if n else f"{more} times")
            + (" (never recorded yet)" if n == 0 else f" ({n} episode recorded there)")
            + " before setting it"
        )
    return {
        "status": "confirmed" if a.confirmed else "to_confirm",
        "episodes": n,
        "needed": CONFIRM_EPISODES,
        "message": message,
        "best_recorded": None
        if best is None or best.pair == rec.pair
        else {
            "biceps_threshold": best.biceps_threshold,
            "triceps_threshold": best.triceps_threshold,
            "episodes": best.episodes,
            "score": best.interval(),
        },
    }


def method(a: TaskAssessment) -> str:
    """How this was chosen, for the "How this was chosen" section and the API."""
    ev = a.evidence
    n_pairs = len(ev.counts)
    per_pair = "one episode per pair" if ev.n_episodes == n_pairs else "repeated pairs"
    return (
        f"Estimated from {ev.n_episodes} recorded episodes at {n_pairs} threshold pairs "
        f"({per_pair}): each episode was scored by the {ev.objective.preset} objective from "
        "its outcome measures (effort, unintended motion, range and the others it weighs), "
        "and a smooth surface over (biceps, triceps) was fitted to the scores (a Gaussian "
        "process), sharing strength between neighbouring pairs and allowing for how much "
        "episodes at one pair vary. The recommended pair has the best expected score of "
        "holding it for a whole session. " + CONFIDENCE_DEFINITION + " The margin is "
        f"{a.delta:.3g} on the score's scale (5% of the gap between the best and the middle "
        "pair, at least 0.05). It is not the chance that the pair is exactly right; several "
        "pairs close together can share one answer."
    )


def _alternative(p: PairScore, counts: Mapping[tuple[float, float], int]) -> dict[str, Any]:
    return {
        "biceps_threshold": p.biceps_threshold,
        "triceps_threshold": p.triceps_threshold,
        "value": p.mean,
        "score": p.interval(),
        "p_within_delta": p.p_within_delta,
        "support": support_of(p.pair, counts),
    }


def measured_at(pair: Sequence[float], evidence: Evidence) -> dict[str, Any]:
    """The outcome metrics recorded at ``pair`` (or, labelled, at the nearest recorded pair)."""
    counts = evidence.counts
    sup = support_of(pair, counts)
    near = tuple(sup["nearest_recorded"])
    episodes = evidence.at(near)  # type: ignore[arg-type]
    metrics = pair_outcomes(
        [{"metrics": o.metrics, "flexion": o.flexion, "extension": o.extension} for o in episodes]
    )
    recorded = not sup["never_recorded"]
    n = len(episodes)
    plural = "s" if n != 1 else ""
    return {
        "biceps_threshold": float(pair[0]),
        "triceps_threshold": float(pair[1]),
        "source": "recorded" if recorded else "nearest_recorded",
        "label": (
            f"measured in {n} episode{plural} at this pair"
            if recorded
            else f"never recorded: measured at the nearest recorded pair ({near[0]:g}, "
            f"{near[1]:g}), {n} episode{plural}"
        ),
        "measured_at": [near[0], near[1]],
        "episodes": n,
        "metrics": metrics,
    }


def recommendation_body(a: TaskAssessment) -> dict[str, Any]:
    """The assessment as a plain dict of ``models.recommendation.Recommendation`` fields."""
    ev = a.evidence
    rec = a.recommended  # raises the assessment's problem when there is none
    raw = a.raw
    assert raw is not None
    counts = ev.counts
    runner = a.runner_up
    return {
        "task": ev.task,
        "biceps_threshold": rec.biceps_threshold,
        "triceps_threshold": rec.triceps_threshold,
        "value": rec.mean,
        "value_definition": value_definition(ev.objective.preset),
        "confidence": raw.confidence,
        "confidence_definition": CONFIDENCE_DEFINITION,
        "support": support_of(rec.pair, counts),
        "alternatives": [_alternative(p, counts) for p in a.alternatives],
        "estimator": "surrogate",
        "objective": objective_summary(ev.objective),
        "score": rec.interval(),
        "p_best": raw.p_best,
        "delta": raw.delta,
        "flags": list(raw.flags) + (["limit"] if a.at_limits else []),
        "messages": messages(a) + limit_messages(a),
        "confirmation": confirmation(a),
        "gap": a.gap,
        "runner_up": list(runner.pair) if runner is not None else None,
        "predicted": measured_at(rec.pair, ev),
        "n_episodes": ev.n_episodes,
        "method": method(a),
    }


def stored_recommendation(
    patient: PatientRow, task: str, *, db: Session, seed: int = 0
) -> dict[str, Any]:
    """What a model stores as what it recommended for ``task`` (the live body, now)."""
    return recommendation_body(assess_task(load_evidence(patient, task, db=db), seed=seed))


def fqe_at(model: ModelRow | None, task: str, pair: tuple[int, int]) -> dict[str, Any] | None:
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


def newest_model(patient: PatientRow, task: str, *, db: Session) -> ModelRow | None:
    """The newest model of ``task``, else the newest combined model covering it."""
    models = db.scalars(
        select(ModelRow).where(ModelRow.patient_id == patient.id).order_by(ModelRow.id.desc())
    ).all()
    return next((m for m in models if m.task == task), None) or next(
        (m for m in models if m.task is None and task in (m.tasks or [])), None
    )


def _data_changed_at(evidence: Evidence, *, db: Session) -> dt.datetime:
    uploaded = db.scalar(
        select(func.max(SessionRow.created_at))
        .join(EpisodeRow, EpisodeRow.session_id == SessionRow.id)
        .where(EpisodeRow.patient_id == evidence.patient_id, EpisodeRow.task == evidence.task)
    )
    if uploaded is not None and uploaded.tzinfo is None:
        uploaded = uploaded.replace(tzinfo=dt.UTC)
    times = [t for t in (uploaded, evidence.objective_updated_at) if t]
    return max(times) if times else dt.datetime.now(dt.UTC)


def recommendation(
    patient: PatientRow, task: str, *, db: Session, seed: int = 0, evidence: Evidence | None = None
) -> registry.ModelRecommendation:
    """``task``'s recommendation now: the assessment, the pair last applied, the newest
    model's evaluation, FQE values and staleness (``evidence``: already loaded)."""
    evidence = evidence or load_evidence(patient, task, db=db)
    body = recommendation_body(assess_task(evidence, seed=seed))
    applied = last_applied(patient, task, db=db)
    current = None
    if applied is not None:
        current = measured_at((applied.biceps_threshold, applied.triceps_threshold), evidence)
        current["applied_at"] = applied.created_at
    model = newest_model(patient, task, db=db)
    rec = (int(body["biceps_threshold"]), int(body["triceps_threshold"]))
    body.update(current=current, fqe=fqe_at(model, task, rec))
    typed = registry.Recommendation.from_stored(
        task, body, model.evaluation if model is not None else None
    )
    base = {f: getattr(typed, f) for f in registry.RECOMMENDATION_FIELDS}
    return registry.ModelRecommendation(
        **base,
        model_id=model.id if model is not None else None,
        model_scope=model.scope if model is not None else None,
        created_at=_data_changed_at(evidence, db=db),
        stale=registry.is_stale(model, db=db) if model is not None else None,
        dynamic=registry.dynamic_of(model, task),
    )


def recommendations(
    patient: PatientRow, *, db: Session, task: str | None = None
) -> list[registry.ModelRecommendation]:
    """Per task with usable episodes (or just ``task``): :func:`recommendation`."""
    tasks = [task] if task is not None else sessions.patient_tasks(patient, db=db)
    items = []
    for t in tasks:
        evidence = load_evidence(patient, t, db=db)
        if evidence.n_episodes:
            items.append(recommendation(patient, t, db=db, evidence=evidence))
    return items


def pair_scores(
    patient: PatientRow, task: str, *, db: Session
) -> dict[tuple[float, float], dict[str, float]]:
    """Per recorded pair: the assessment's score with its interval (the heatmap's default
    layer and the report's evidence rows); empty for a task with no trainable episode."""
    return recorded_scores(load_evidence(patient, task, db=db))


def recorded_scores(evidence: Evidence) -> dict[tuple[float, float], dict[str, float]]:
    """Per recorded pair of ``evidence``: its score in the assessment, with its interval."""
    if evidence.n_episodes == 0:
        return {}
    a = assess_task(evidence)
    return {p: a.pairs[p].interval() for p in evidence.counts}


def outcomes_with_scores(patient: PatientRow, task: str, *, db: Session) -> dict[str, Any]:
    """The outcomes answer (``backend.outcomes.queries.outcomes_answer``) with each recorded pair's
    score from the task's assessment: what ``GET .../outcomes`` and ``exotune outcomes``
    answer."""
    evidence = load_evidence(patient, task, db=db)
    return outcomes_answer(
        patient,
        task,
        db=db,
        scores=recorded_scores(evidence),
        objective=objective_summary(evidence.objective),
    )
