"""Ground truth for the validation harness: true pair values and normalised regret.

``docs/design/outcomes.md`` ("The ground-truth score", "The validation harness"):

* a pair's **true value** for a simulated patient and task is the mean of
  ``models.simulator.true_score`` over at least 20 common-random-number episodes
  (``paired=True``: every pair sees the same user realisations);
* **regret** of a chosen pair = ``(best - chosen) / (best - median)`` over the
  true values of the grid the harness records on: 0 is the best grid pair, 1 the
  median pair.  A chosen pair off the grid (an unrecorded pair) is simulated the
  same way;
* a **value** that is not a grid pair's (the closed-loop dynamic policy's true
  score, ``TrueValues.closed_loop``) is put on the same scale by
  ``value_regret``: ``(best - value) / (best - median)``, negative when it beats
  the best static pair; ``closed_loop_value`` runs a policy in closed loop on the
  simulator and scores it exactly as ``TrueValues`` scores a static pair (same
  episode seeds, duration and clock), so the two compare episode for episode.

These definitions were fixed before any tuning and are never changed to suit a
method.  Populations (``models.simulator.sample_population``) for choosing
defaults, for held-out confirmation and for the reported figures use different
seeds: ``TRAINING_SEED``, ``HELDOUT_SEED`` and ``REPORT_SEED``.

Pure numpy; nothing here imports ``backend``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.policy import (
    DEFAULT_DT_S,
    DEFAULT_MAX_STEP,
    DEFAULT_MIN_DWELL_S,
    PolicyFn,
    PolicyLimitError,
    Range,
    finite_number,
)
from models.simulator import (
    PatientProfile,
    SimulatedEpisode,
    simulate_closed_loop,
    simulate_episodes,
    true_score,
)
from models.stats import interval

TRUTH_EPISODES = 20
TRUTH_SEED = 7_000_001
TRAINING_SEED = 101
HELDOUT_SEED = 202
REPORT_SEED = 303

Pair = tuple[float, float]


@dataclass
class TrueValues:
    """True values of pairs for one simulated patient and task (cached as asked)."""

    profile: PatientProfile
    task: str
    episodes: int = TRUTH_EPISODES
    duration_s: float = 40.0
    seed: int = TRUTH_SEED
    values: dict[Pair, float] = field(default_factory=dict)

    def of(self, pairs: Iterable[Pair]) -> dict[Pair, float]:
        """True values of ``pairs`` (simulating those not known yet)."""
        wanted = [(float(b), float(t)) for b, t in pairs]
        todo = sorted({p for p in wanted if p not in self.values})
        if todo:
            eps = simulate_episodes(
                self.task,
                todo,
                profile=self.profile,
                episodes_per_pair=self.episodes,
                duration_s=self.duration_s,
                seed=self.seed,
                paired=True,
            )
            sums: dict[Pair, list[float]] = {}
            for e in eps:
                sums.setdefault((e.biceps_threshold, e.triceps_threshold), []).append(
                    true_score(e.truth)
                )
            for p, v in sums.items():
                self.values[p] = float(np.mean(v))
        return {p: self.values[p] for p in wanted}

    def closed_loop(self, policy_fn: PolicyFn, **limits: Any) -> dict[str, float | None]:
        """The true value of running ``policy_fn`` in closed loop (``closed_loop_value``,
        ``limits``: its ``min_dwell_s``, ``max_step``, ``trained_range``), on this truth's
        episodes, seed and duration: episode ``k`` meets the user of episode ``k`` of every
        static pair here, so the value compares with ``of()``'s episode for episode."""
        return closed_loop_value(
            policy_fn,
            self.profile,
            self.task,
            episodes=self.episodes,
            seed=self.seed,
            duration_s=self.duration_s,
            **limits,
        )


def true_sample_scores(ep: SimulatedEpisode) -> np.ndarray:
    """``true_score`` spread over the episode's samples: their mean is ``true_score(ep)``.

    Sample ``i`` carries ``1 - |angle - target| / 20 - (E_b + E_t) / 100`` and its share
    of the unintended motion (the move from ``i`` to ``i + 1`` while the user meant to
    hold still, per minute of the episode, / 86), so a time bin's mean is that bin's
    part of the score (the oracle of ``bench/bench_guard.py`` stitches bins with it).
    """
    t = ep.truth
    n = len(ep.time_s)
    minutes = float(t["duration_min"])
    moved = np.zeros(n)
    moved[:-1] = np.abs(np.diff(ep.angle_deg)) * t["hold_mask"][:-1]
    return (
        1.0
        - np.abs(ep.angle_deg - t["target_angle_deg"]) / 20.0
        - (ep.biceps_effort + ep.triceps_effort) / 100.0
        - moved * n / minutes / 86.0
    )


def value_regret(truth: TrueValues, grid: Sequence[Pair], value: float) -> float:
    """A true value on the regret scale of ``grid``: ``(best - value) / (best - median)``.

    0 = the best grid pair's value, 1 = the median's; negative when ``value`` beats
    the best grid pair (a dynamic policy may).
    """
    grid_values = np.array(list(truth.of(grid).values()))
    best = float(grid_values.max())
    median = float(np.median(grid_values))
    span = best - median
    if span <= 1e-12:
        return 0.0
    return (best - float(value)) / span


def regret(truth: TrueValues, grid: Sequence[Pair], chosen: Pair) -> float:
    """Normalised regret of ``chosen`` on ``grid``: 0 = the best grid pair, 1 = the median."""
    truth.of(grid)  # the grid first, as before (cached): a chosen pair off it is simulated after
    value = truth.of([chosen])[(float(chosen[0]), float(chosen[1]))]
    return value_regret(truth, grid, value)


def within_delta(
    truth: TrueValues, grid: Sequence[Pair], chosen: Pair, share: float = 0.05
) -> bool:
    """Whether ``chosen`` is truly within delta = share x (best - median) of the best grid pair."""
    return regret(truth, grid, chosen) <= share + 1e-12


def closed_loop_value(
    policy_fn: PolicyFn,
    profile: PatientProfile,
    task: str,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    dt_s: float = DEFAULT_DT_S,
    min_dwell_s: float = DEFAULT_MIN_DWELL_S,
    max_step: float | None = DEFAULT_MAX_STEP,
    trained_range: Range | None = None,
    duration_s: float | None = None,
) -> dict[str, float | None]:
    """The true value of running ``policy_fn`` held by the limits, ``{"mean", "ci_low", "ci_high"}``.

    ``true_score`` (``models.simulator``) of each closed-loop episode: the mean
    as ``TrueValues`` takes it, with the 95% t-interval half-width of
    ``models.stats.interval`` (None below two episodes).  Episodes, seed,
    duration and clock default to those of ``models.ground_truth.TrueValues``
    (20 episodes, ``TRUTH_SEED``, 40 s, 20 Hz) and use the same common random
    numbers: episode ``k`` here meets the user realisation of episode ``k`` of
    every static pair there, so a policy that always answers one pair has
    exactly that pair's true value.  ``dt_s`` is the simulator's sample
    interval (keep 0.05 to compare with ``TrueValues``).
    """
    dt = finite_number(dt_s, "dt_s")
    if not math.isfinite(dt) or dt <= 0:
        raise PolicyLimitError(
            f"dt_s must be a positive finite number of seconds, got {dt_s!r}", "dt_s"
        )
    eps = simulate_closed_loop(
        task,
        policy_fn,
        profile=profile,
        episodes=TRUTH_EPISODES if episodes is None else episodes,
        duration_s=40.0 if duration_s is None else duration_s,
        rate_hz=1.0 / dt,
        seed=TRUTH_SEED if seed is None else seed,
        min_dwell_s=min_dwell_s,
        max_step=max_step,
        trained_range=trained_range,
    )
    scores = [true_score(e) for e in eps]
    ci = interval(scores)
    if not scores:
        return ci
    # the mean as TrueValues takes it (np.mean), so a held pair's value is equal, not close
    mean = float(np.mean(scores))
    if ci["ci_low"] is None or ci["ci_high"] is None or ci["mean"] is None:
        return {"mean": mean, "ci_low": None, "ci_high": None}
    half = ci["ci_high"] - ci["mean"]
    return {"mean": mean, "ci_low": mean - half, "ci_high": mean + half}
