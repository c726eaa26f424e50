"""What the patient felt: of two recorded threshold pairs of a task, which felt better.

A preference is stored per patient and task (table ``preference``): the pair that felt
better and the one that felt worse, or the two "about the same" (``same``), with an
optional note, who recorded it and when. Both pairs must be recorded for the task (an
episode of the task at each), lie within the device's limits (0 to 100) and differ.
``backend.recommendations.evidence.load_evidence`` reads them with the task's episodes,
so they enter the one assessment and its fingerprint (ADR 0026). Routes:
``backend/api/preferences.py``.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import rows
from backend.db import PatientRow, PreferenceRow
from backend.errors import Invalid, NotFound
from backend.outcomes.queries import require_recorded

#: the device's threshold range (either muscle)
DEVICE_LIMITS = (0.0, 100.0)
#: the newest preferences of a task that the assessment counts (each costs a solve of the
#: surface in every EP sweep; a fitting records a handful)
COUNTED = 50


@dataclass(frozen=True)
class Preference:
    """One stored preference as the assessment reads it."""

    better: tuple[float, float]
    worse: tuple[float, float]
    same: bool
    #: when it was recorded (UTC): which rounds of a fitting it belongs to (``Evidence.upto``);
    #: not part of what the assessment depends on
    recorded_at: dt.datetime | None = field(default=None, compare=False, repr=False)


def _pair(value: Any, field: str) -> tuple[float, float]:
    """``[biceps, triceps]`` as floats within the device's limits; an :class:`Invalid`
    naming ``field`` otherwise (the schema checks the same first)."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise Invalid(f"{field} must be a pair [biceps, triceps], not {value!r}", column=field)
    out = []
    for muscle, v in zip(("biceps", "triceps"), value, strict=True):
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        lo, hi = DEVICE_LIMITS
        if not ok or not lo <= v <= hi:
            raise Invalid(
                f"{field}: the {muscle} threshold must be a number {lo:g} to {hi:g}, not {v!r}",
                column=field,
            )
        out.append(float(v))
    return out[0], out[1]


def record_preference(
    patient: PatientRow,
    task: str,
    better: Any,
    worse: Any,
    *,
    same: bool = False,
    note: str | None = None,
    db: Session,
    created_by: str | None = None,
    created_by_name: str | None = None,
) -> PreferenceRow:
    """Store that ``better`` felt better than ``worse`` (or, ``same``, about the same).

    An :class:`Invalid` naming ``better`` or ``worse`` for a malformed pair or two equal
    pairs; a :class:`NotFound` naming the pair the patient never recorded for ``task``.
    Nothing is written unless every check passed.
    """
    b = _pair(better, "better")
    w = _pair(worse, "worse")
    if b == w:
        raise Invalid(
            f"better and worse are the same pair ({b[0]:g}, {b[1]:g}): compare two different pairs",
            column="worse",
        )
    require_recorded(patient, task, b, db=db, column="better")
    require_recorded(patient, task, w, db=db, column="worse")
    row = PreferenceRow(
        patient_id=patient.id,
        task=task,
        better_biceps=b[0],
        better_triceps=b[1],
        worse_biceps=w[0],
        worse_triceps=w[1],
        same=bool(same),
        note=note,
        created_by=created_by,
        created_by_name=created_by_name,
    )
    db.add(row)
    db.flush()
    return row


def list_preferences(
    patient: PatientRow, *, db: Session, task: str | None = None, limit: int = 50, offset: int = 0
) -> tuple[list[PreferenceRow], int]:
    """A patient's preferences, newest first (optionally of one task)."""
    return rows.patient_page(
        PreferenceRow, patient.id, db=db, task=task, limit=limit, offset=offset
    )


def delete_preference(patient: PatientRow, preference_id: int, *, db: Session) -> None:
    """Delete one of the patient's preferences; a :class:`NotFound` for any other id."""
    row = db.get(PreferenceRow, preference_id)
    if row is None or row.patient_id != patient.id:
        raise NotFound(
            f"patient {patient.code} has no preference {preference_id}", column="preference_id"
        )
    db.delete(row)
    db.flush()


def preferences_of(patient: PatientRow, task: str, *, db: Session) -> tuple[Preference, ...]:
    """The task's newest ``COUNTED`` preferences in the order recorded (what the assessment
    reads)."""
    found = db.execute(
        select(
            PreferenceRow.better_biceps,
            PreferenceRow.better_triceps,
            PreferenceRow.worse_biceps,
            PreferenceRow.worse_triceps,
            PreferenceRow.same,
            PreferenceRow.created_at,
        )
        .where(PreferenceRow.patient_id == patient.id, PreferenceRow.task == task)
        .order_by(PreferenceRow.id.desc())
        .limit(COUNTED)
    ).all()
    return tuple(
        Preference(
            better=(bb, bt),
            worse=(wb, wt),
            same=bool(same),
            recorded_at=at if at is None or at.tzinfo else at.replace(tzinfo=dt.UTC),
        )
        for bb, bt, wb, wt, same, at in reversed(found)
    )
