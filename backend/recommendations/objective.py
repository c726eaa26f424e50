"""The clinical objective a patient's task is ranked by, and its threshold bounds: stored,
read and answered.

One row per patient and task (table ``objective_setting``); no row means the default
objective (``models.objective``) and ``DEFAULT_BOUNDS``. What is stored must be usable
by every reader: weights are bounded (``models.objective.WEIGHT_MAX``) and kept
normalised, and a stored row that no longer makes an objective (a value stored before
the bounds existed, a metric retired since) is refused by :func:`objective_of` with a
:class:`~backend.errors.Conflict` naming the setting, never a 500.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Mapping
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db import ObjectiveRow, PatientRow
from backend.errors import Conflict, Invalid
from models.objective import Objective, ObjectiveError, presets
from models.outcomes import metric_registry

#: Threshold bounds when neither the request nor the stored objective gives any
#: (the default range of proposals; recorded pairs outside it still count).
DEFAULT_BOUNDS = {"biceps": [10, 65], "triceps": [10, 65]}


def stored_row(patient: PatientRow, task: str, *, db: Session) -> ObjectiveRow | None:
    """The stored objective of ``task``, if any."""
    return db.scalar(
        select(ObjectiveRow).where(ObjectiveRow.patient_id == patient.id, ObjectiveRow.task == task)
    )


def objective_from_row(row: ObjectiveRow) -> Objective:
    """The objective a stored row makes; a :class:`Conflict` naming the setting when it
    makes none."""
    preset = None if row.preset == "custom" else row.preset
    try:
        return Objective.make(preset=preset, weights=row.weights, rating_weight=row.rating_weight)
    except ObjectiveError as exc:
        raise Conflict(
            f"the stored objective of task {row.task!r} cannot be used ({exc}): store a preset "
            "or valid weights with PUT .../objective",
            column=f"objective.{exc.field}" if exc.field else "objective",
        ) from exc


def objective_of(
    patient: PatientRow, task: str, *, db: Session
) -> tuple[Objective, dict[str, list[int]] | None, ObjectiveRow | None]:
    """The patient's objective for ``task``, its stored bounds (None: the defaults) and the
    stored row (None: nothing stored)."""
    row = stored_row(patient, task, db=db)
    if row is None:
        return Objective.make(), None, None
    bounds = check_bounds(row.bounds) if row.bounds is not None else None
    return objective_from_row(row), bounds, row


def check_bounds(value: Any) -> dict[str, list[int]]:  # noqa: ANN401
    """``{"biceps": [lo, hi], "triceps": [lo, hi]}`` as integers in 0..100 with lo < hi;
    an :class:`Invalid` naming the bound otherwise."""
    if not isinstance(value, Mapping):
        raise Invalid('bounds must be {"biceps": [lo, hi], "triceps": [lo, hi]}', column="bounds")
    unknown = sorted(set(value) - {"biceps", "triceps"})
    if unknown:
        raise Invalid(f"unknown muscle {unknown[0]!r} in bounds", column=f"bounds.{unknown[0]}")
    out: dict[str, list[int]] = {}
    for muscle in ("biceps", "triceps"):
        col = f"bounds.{muscle}"
        pair = value.get(muscle)
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise Invalid(f"bounds for {muscle} must be [lo, hi]", column=col)
        nums = []
        for v in pair:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise Invalid(f"bounds for {muscle} must be numbers, got {list(pair)}", column=col)
            if float(v) != int(v):
                raise Invalid(f"bounds for {muscle} must be integers, got {list(pair)}", column=col)
            nums.append(int(v))
        lo, hi = nums
        if not (0 <= lo <= 100 and 0 <= hi <= 100):
            raise Invalid(
                f"bounds for {muscle} must lie within 0..100 (device units), got {[lo, hi]}",
                column=col,
            )
        if lo >= hi:
            raise Invalid(f"bounds for {muscle}: lo must be below hi, got {[lo, hi]}", column=col)
        out[muscle] = [lo, hi]
    return out


def set_objective(
    patient: PatientRow,
    task: str,
    *,
    db: Session,
    preset: str | None = None,
    weights: Mapping[str, float] | None = None,
    rating_weight: float | None = None,
    bounds: Mapping[str, Any] | None = None,
    updated_by: str | None = None,
) -> ObjectiveRow:
    """Store the objective of ``task`` (replacing any): an :class:`Invalid` naming the field,
    and nothing stored, for an unknown preset or metric, a weight out of range or bad
    bounds. Custom weights are stored normalised (they sum to 1)."""
    try:
        objective = Objective.make(preset=preset, weights=weights, rating_weight=rating_weight)
    except ObjectiveError as exc:
        raise Invalid(str(exc), column=exc.field) from exc
    checked = check_bounds(bounds) if bounds is not None else None
    row = stored_row(patient, task, db=db)
    if row is None:
        row = ObjectiveRow(patient_id=patient.id, task=task)
        db.add(row)
    row.preset = objective.preset
    row.weights = dict(objective.weights) if weights else None
    row.rating_weight = rating_weight
    row.bounds = checked
    row.updated_by = updated_by
    row.updated_at = dt.datetime.now(dt.UTC)
    db.flush()
    return row


def objective_summary(objective: Objective) -> dict[str, Any]:
    """Which objective scored: its preset, weights and rating weight (as answers show it)."""
    return {
        "preset": objective.preset,
        "weights": dict(objective.weights),
        "rating_weight": objective.rating_weight,
        "sensor_weights": dict(objective.sensors),
    }


def objective_answer(patient: PatientRow, task: str, *, db: Session) -> dict[str, Any]:
    """What ``GET .../objective`` answers: the stored objective or the default, the presets
    and the metrics they weigh."""
    objective, bounds, row = objective_of(patient, task, db=db)
    return {
        "task": task,
        "stored": row is not None,
        **objective.as_dict(),
        "bounds": bounds,
        "default_bounds": DEFAULT_BOUNDS,
        "updated_at": row.updated_at if row is not None else None,
        "updated_by": row.updated_by if row is not None else None,
        "presets": presets(),
        "metrics": metric_registry(),
    }
