"""The evidence's episodes per pair: counted once, in the order first recorded, read-only.

A large patient (tens of thousands of episodes) had them counted again by every reader
(the assessment, the answer's words, each of ten proposals' reasons): seconds per request
(docs/benchmarks.md, "Proposals on a large patient").
"""

from __future__ import annotations

import numpy as np
import pytest

from backend.outcomes.queries import StoredOutcome
from backend.recommendations.evidence import Evidence
from models.objective import Objective

# interleaved, repeated, non-integer: the count must follow the episodes' order
PAIRS = [(30.0, 20.0), (20.0, 20.0), (30.0, 20.0), (42.5, 17.25), (20.0, 20.0), (30.0, 20.0)]


def _evidence(pairs: list[tuple[float, float]]) -> Evidence:
    outs = tuple(
        StoredOutcome(i + 1, 1, "vertical", b, t, None, None, {}, {}, {})
        for i, (b, t) in enumerate(pairs)
    )
    return Evidence(
        patient_id=1,
        patient_code="P-COUNTS",
        task="vertical",
        outcomes=outs,
        objective=Objective.make(),
        objective_stored=False,
        objective_updated_at=None,
        bounds={"biceps": [10, 65], "triceps": [10, 65]},
        bounds_source="default",
        pairs=np.array([o.pair for o in outs], dtype=float).reshape(-1, 2),
        scores=np.zeros(len(outs)),
    )


def test_counts_are_the_episodes_per_pair_in_the_order_first_recorded():
    ev = _evidence(PAIRS)
    naive: dict[tuple[float, float], int] = {}
    for o in ev.outcomes:
        naive[o.pair] = naive.get(o.pair, 0) + 1
    assert list(ev.counts.items()) == list(naive.items())
    assert list(ev.counts.items()) == [((30.0, 20.0), 3), ((20.0, 20.0), 2), ((42.5, 17.25), 1)]
    assert all(type(v) is float for p in ev.counts for v in p)
    assert dict(_evidence([]).counts) == {}


def test_counts_are_counted_once_and_cannot_be_changed():
    ev = _evidence(PAIRS)
    assert ev.counts is ev.counts
    with pytest.raises(TypeError):
        ev.counts[(30.0, 20.0)] = 0  # type: ignore[index]
    assert ev.counts[(30.0, 20.0)] == 3
