"""What every ``exotune`` command shares: the error type, settings, database, progress, output."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from backend.db import Database, PatientRow
    from backend.settings import Settings
    from models.recommendation import Recommendation

T = TypeVar("T")


class CliError(Exception):
    """A failure the user can act on: printed without a traceback, exit status 1."""


def progress(label: str) -> Callable[..., None]:
    """A one-line progress bar on stderr (only when it is a terminal, else one line at the end)."""
    tty = sys.stderr.isatty()
    finished = [False]

    def update(done: int, total: int, what: str = "") -> None:
        if finished[0]:
            return
        if tty:
            width = 30
            filled = int(width * done / max(total, 1))
            sys.stderr.write(
                f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} {what[:30]:30}"
            )
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif done >= total:
            print(f"{label}: {done}/{total} {what}", file=sys.stderr)
        finished[0] = done >= total

    return update


def settings() -> Settings:
    from pydantic import ValidationError

    from backend.settings import get_settings

    try:
        return get_settings()
    except ValidationError as exc:
        raise CliError("invalid settings: " + "; ".join(e["msg"] for e in exc.errors())) from exc


def database(*, background_checkpoints: bool = False) -> tuple[Settings, Database]:
    """The settings and the migrated database (``backend.db.Database`` for the flag)."""
    from backend import migrate
    from backend.db import Database

    s = settings()
    s.ensure_data_dir()
    migrate.upgrade(s.database_url)
    return s, Database(s.database_url, background_checkpoints=background_checkpoints)


def refresh_outcomes(db: Database) -> int:
    """Recompute outcomes stored by an older ``OUTCOMES_VERSION`` (or missing), in batches."""
    from backend.outcomes import service

    return service.refresh(db, progress=progress("recomputing episode outcomes"))


def patient(code: str, *, db: Session) -> PatientRow:
    from backend import patients

    p = patients.get_patient_by_code(code, db=db)
    if p is None:
        raise CliError(f"no patient with code {code!r}")
    return p


def run(fn: Callable[[], T]) -> T:
    """``fn()``, with a use case's refusal (a domain error) turned into a readable CLI failure."""
    from backend.errors import DomainError

    try:
        return fn()
    except DomainError as exc:
        raise CliError("; ".join(p.message for p in exc.problems)) from exc


def where(row: int | None, column: str | None) -> str:
    """`` (row 3, column angle)`` for a problem, or nothing."""
    text = ", ".join(x for x in (row and f"row {row}", column and f"column {column}") if x)
    return f" ({text})" if text else ""


def recommendation_lines(rec: Recommendation) -> Iterable[str]:
    """How ``train`` and ``recommend`` print one task's recommendation."""
    sup = rec.support
    mark = (
        "never recorded" if sup.never_recorded else f"{sup.episodes_there} episodes recorded there"
    )
    confidence = f"{rec.confidence:.0%}" if rec.confidence is not None else "n/a"
    yield (
        f"{rec.task}: biceps {rec.biceps_threshold:g}, triceps {rec.triceps_threshold:g}  "
        f"confidence {confidence}  ({mark}; nearest recorded {sup.nearest_recorded})"
    )
    if rec.objective is not None:
        yield f"   objective: {rec.objective.get('preset')} {rec.objective.get('weights')}"
    if rec.gap is not None:
        yield (
            f"   better than the runner-up by {rec.gap['mean']:.3g} "
            f"(95% interval {rec.gap['ci_low']:.3g} to {rec.gap['ci_high']:.3g}); "
            f"chance it is the best {rec.p_best:.0%}"
        )
    for message in rec.messages:
        yield f"   note: {message}"
    alts = ", ".join(f"({a.biceps_threshold:g}, {a.triceps_threshold:g})" for a in rec.alternatives)
    yield f"   alternatives: {alts or 'none'}"
    ev = rec.evaluation
    td = ev.get("td_error")
    if td is None:
        yield "   evaluation: none"
        return
    yield (
        f"   evaluation: {'held-out' if ev.get('held_out') else 'training'} episodes "
        f"{ev.get('n_episodes')}, TD error {td:.4g}"
    )
    rc = ev.get("rank_correlation")
    if rc is not None:
        yield f"   predicted vs observed reward across recorded pairs: rank correlation {rc:.2f}"


def as_json(value: Any) -> Any:
    """Recommendations (typed) as plain JSON-able values, everything else unchanged."""
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return to_dict()
    if isinstance(value, dict):
        return {k: as_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [as_json(v) for v in value]
    return value
