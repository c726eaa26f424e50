"""The ``episode_outcome`` rows of just-stored episodes: computed and inserted at upload.

``models.episode_outcomes.compute`` computes (``outcomes_many`` in batches); ``store``
inserts the rows inside the caller's transaction (``sessions.import_session``'s, or
``backend.outcomes.service.refresh``'s), the JSON columns serialised once with orjson.
It imports no other ``backend`` package but ``db``: ``backend.sessions`` imports it, and
``backend.outcomes.service`` imports ``backend.sessions`` (no cycle, ADR 0022).

The per-movement table is stored as columnar JSON in the episode's row (one row per
episode, ``{column: [value, ...]}``), not as one row per movement: a 1,000,000-sample
upload has tens of thousands of movements, and nothing reads movements across
episodes; see docs/benchmarks.md ("Outcomes at upload") for the measurement.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import orjson
from sqlalchemy import JSON, DateTime, Integer, column, table
from sqlalchemy.orm import Session
from sqlalchemy.types import TypeDecorator

from backend.db import OutcomeRow, utcnow
from models import outcomes as om
from models.episode import Episode as DataEpisode
from models.episode_outcomes import compute


def serialised_rows(episodes: Sequence[DataEpisode]) -> list[dict]:
    """``episode_outcome`` rows of ``episodes`` but their ``episode_id``, the JSON columns
    as text (``_FAST``)."""
    now = utcnow()
    results = compute(episodes)
    return [
        {
            "outcomes_version": o.outcomes_version,
            "metrics": orjson.dumps(o.metrics).decode(),
            "flexion": orjson.dumps(o.flexion).decode(),
            "extension": orjson.dumps(o.extension).decode(),
            "movements": orjson.dumps(table, option=orjson.OPT_SERIALIZE_NUMPY).decode(),
            "computed_at": now,
        }
        for o, table in zip(results, om.movement_arrays(results), strict=True)
    ]


def outcome_rows(episode_ids: Sequence[int], episodes: Sequence[DataEpisode]) -> list[dict]:
    """``episode_outcome`` rows for stored episodes (ids in the same order as ``episodes``)
    with the JSON columns as values (migration 0007 inserts them through JSON columns)."""
    return [
        {**r, "episode_id": ep_id, **{c: orjson.loads(r[c]) for c in _JSON_COLUMNS}}
        for ep_id, r in zip(episode_ids, serialised_rows(episodes), strict=True)
    ]


class _SerialisedJSON(TypeDecorator):
    """A JSON column whose values arrive already serialised (text): bound as they are."""

    impl = JSON
    cache_ok = True

    def bind_processor(self, dialect: Any) -> None:  # noqa: ARG002 - no processing
        return None


_JSON_COLUMNS = ("metrics", "flexion", "extension", "movements")
#: ``episode_outcome`` with its JSON columns bound as text: ``store`` serialises them with
#: orjson (the JSON type's ``json.dumps`` was a third of the upload's outcome cost); SQLite
#: keeps the text, PostgreSQL casts it (``::JSON``).
_FAST = table(
    OutcomeRow.__tablename__,
    column("episode_id", Integer),
    column("outcomes_version", Integer),
    *(column(c, _SerialisedJSON()) for c in _JSON_COLUMNS),
    column("computed_at", DateTime(timezone=True)),
)


def store(
    episode_ids: Sequence[int],
    episodes: Sequence[DataEpisode],
    *,
    db: Session,
    rows: list[dict] | None = None,
) -> None:
    """Insert the outcomes of just-stored episodes (the caller's transaction): ``rows``,
    their ``serialised_rows`` when the caller computed them already, else computed now."""
    rows = serialised_rows(episodes) if rows is None else rows
    for ep_id, r in zip(episode_ids, rows, strict=True):
        r["episode_id"] = ep_id
    if rows:
        db.execute(_FAST.insert(), rows)
