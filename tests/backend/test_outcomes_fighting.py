"""The ``fighting`` annotation reaches ``fighting_share``; an empty cell (NaN) is not fighting."""

from __future__ import annotations

import numpy as np
import pytest

from backend.outcomes.store import compute
from models.episode import Episode


def _episode(fighting: np.ndarray) -> Episode:
    n = len(fighting)
    t = np.arange(n) * 0.05
    return Episode(
        task="vertical",
        biceps_threshold=30,
        triceps_threshold=30,
        time_s=t,
        angle_deg=40 + 30 * np.sin(t),
        biceps_effort=np.full(n, 10.0),
        triceps_effort=np.full(n, 5.0),
        channels={"fighting": fighting},
    )


def test_fighting_share_counts_only_true_samples():
    f = np.zeros(100)
    f[:25] = 1.0
    f[25:50] = np.nan  # not annotated
    (out,) = compute([_episode(f)])
    assert out.metrics["fighting_share"] == pytest.approx(0.25)


def test_without_the_annotation_there_is_no_fighting_share():
    e = _episode(np.zeros(100))
    e.channels = {}
    (out,) = compute([e])
    assert out.metrics["fighting_share"] is None
