"""Outcomes of :class:`~models.episode.Episode` values, and of windows of them.

``models.outcomes`` works on plain arrays and knows no episode class; this module is the
one bridge: ``compute`` runs ``outcomes_many`` over episodes (in batches, with their
annotation and pressure channels where every episode has them), for uploads
(``backend.outcomes.store``), ``exotune outcomes-check`` and the guard's objective table
(``models.ope.objective_table``, which scores windows of episodes: ``window``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models import outcomes as om
from models.episode import Episode

#: The annotation channel that gives ``fighting_share`` (nonzero: the person fought the device).
FIGHTING = "fighting"
#: The pressure channels that give ``interaction_force`` (both needed).
PRESSURE = ("daq_0", "daq_1")
#: ``compute`` runs ``outcomes_many`` on batches of episodes of about this many samples:
#: its few dozen temporaries per sample then stay small (a 1,000,000-row upload's were
#: ~100 MB at once), for the same results (each episode's outcomes are its own).
BATCH_SAMPLES = 1 << 17


def compute(episodes: Sequence[Episode]) -> list[om.EpisodeOutcomes]:
    """Outcomes of ``episodes`` (``models.outcomes.outcomes_many``, in batches of about
    ``BATCH_SAMPLES`` samples).

    The ``fighting`` channel is passed when every episode has one (1 is True; 0 and an
    empty cell, NaN, are not), the pressure channels (``PRESSURE``) when every episode
    has both.
    """
    if not episodes:
        return []
    with_fighting = all(FIGHTING in e.channels for e in episodes)
    with_pressure = all(all(c in e.channels for c in PRESSURE) for e in episodes)
    out: list[om.EpisodeOutcomes] = []
    lo, size = 0, 0
    for hi, e in enumerate(episodes, 1):
        size += e.samples
        if size >= BATCH_SAMPLES or hi == len(episodes):
            out.extend(_compute_batch(episodes[lo:hi], with_fighting, with_pressure))
            lo, size = hi, 0
    return out


def _compute_batch(
    episodes: Sequence[Episode], with_fighting: bool, with_pressure: bool = False
) -> list[om.EpisodeOutcomes]:
    counts = np.fromiter((e.samples for e in episodes), dtype=np.int64, count=len(episodes))
    starts = np.zeros(len(episodes), dtype=np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    fighting = None
    if with_fighting:
        fighting = np.concatenate([e.channels[FIGHTING] for e in episodes]) > 0.5  # NaN: unknown
    pressure = None
    if with_pressure:
        pressure = np.stack([np.concatenate([e.channels[c] for e in episodes]) for c in PRESSURE])
    return om.outcomes_many(
        np.concatenate([e.time_s for e in episodes]),
        np.concatenate([e.angle_deg for e in episodes]),
        np.concatenate([e.biceps_effort for e in episodes]),
        np.concatenate([e.triceps_effort for e in episodes]),
        starts,
        fighting,
        pressure,
    )


def window(ep: Episode, start_s: float, end_s: float) -> Episode:
    """The samples of ``ep`` whose elapsed time lies in ``[start_s, end_s)``, as an episode
    of the same pair, task and channels (its outcomes are those of that stretch alone)."""
    elapsed = ep.time_s - ep.time_s[0]
    keep = (elapsed >= start_s) & (elapsed < end_s)
    return Episode(
        task=ep.task,
        biceps_threshold=ep.biceps_threshold,
        triceps_threshold=ep.triceps_threshold,
        time_s=ep.time_s[keep],
        angle_deg=ep.angle_deg[keep],
        biceps_effort=ep.biceps_effort[keep],
        triceps_effort=ep.triceps_effort[keep],
        biceps_gain=ep.biceps_gain,
        triceps_gain=ep.triceps_gain,
        index=ep.index,
        id=ep.id,
        channels={k: v[keep] for k, v in ep.channels.items()},
        checked=True,
    )


__all__ = ["BATCH_SAMPLES", "FIGHTING", "PRESSURE", "compute", "window"]
