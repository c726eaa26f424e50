"""The guard: offer a threshold policy that changes during the task only where it beats holding one pair.

Per patient and task (ADR 0027, ``docs/design/mqf.md``, "The guard"):

* **Candidates** (in support by construction): schedules that start at one recorded
  pair and, from a switch time, move to another in the device's steps (``models.policy``:
  one change per 2 s, at most 5 units per threshold), where one end is the held pair
  (the recommendation the clinician starts from) and every pair on the way was recorded.
  The switch times are ``SWITCH_TIMES_S``.
* **Selection, pessimistic**: each recorded pair's episodes are split in two halves
  (alternately, in their order).  The candidate with the highest *lower* 95% bound of its
  gain over the held pair on the first half is chosen (``models.ope.estimate``); its gain
  is then valued on the second half only, so the interval the guard reads is not the one
  the choice maximised (no winner's curse).
* **Decision**: offered only when that interval's lower end is above zero and, given the
  task's ``models.ope.objective_table`` (the score the card ranks pairs by, on 10 s
  windows), the same change's gain there, on the same half, is surely above zero too
  (``AGREE``; ADR 0029); otherwise the answer is to hold the pair.

``decide`` is pure (numpy, no torch): the training run calls it for each task and stores
its answer in the model's manifest (``recommendations[task]["dynamic"]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.ope import Estimate, OPEError, Pair, PhaseTable, estimate, schedule_pairs
from models.policy import DEFAULT_DT_S, PolicyFn

#: Times (s from the start of the task) at which a schedule may start to move.
SWITCH_TIMES_S = (10.0, 20.0, 30.0)
#: How the score the pairs are ranked by must agree before a change is offered (ADR 0029):
#: ``lcb``, the lower end of its gain's 95% interval above zero; ``mean``, its mean.
AGREE = "lcb"
#: Fewest episodes of a pair in each half for the pair to be used (two for a variance).
MIN_EPISODES_PER_HALF = 2
METHOD = (
    "time-stitched off-policy value (2 s bins) of in-support schedules; chosen by the "
    "lower 95% bound on half of each pair's episodes, valued on the other half"
)


@dataclass(frozen=True)
class Schedule:
    """Hold ``start``, then from ``switch_s`` move to ``end`` in the device's steps."""

    start: Pair
    end: Pair
    switch_s: float

    def pairs(self, table: PhaseTable) -> list[Pair]:
        return schedule_pairs(self.start, self.end, self.switch_s, table.bins, table.bin_s)

    def policy(self, dt_s: float = DEFAULT_DT_S) -> PolicyFn:
        """The schedule as a closed-loop policy (``models.simulator.simulate_closed_loop``
        asks once per sample, ``dt_s`` apart): its raw answer by elapsed time; the device's
        hold makes the steps."""
        calls = [0]
        start, end = np.array(self.start), np.array(self.end)

        def answer(states: np.ndarray) -> np.ndarray:
            t = calls[0] * dt_s
            calls[0] += 1
            pair = start if t < self.switch_s - 1e-9 else end
            return np.repeat(pair[None], np.asarray(states).shape[0], axis=0)

        return answer

    def as_dict(self) -> list[dict[str, Any]]:
        return [
            {"from_s": 0.0, "pair": list(self.start)},
            {"from_s": self.switch_s, "pair": list(self.end)},
        ]


def halves(table: PhaseTable) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of the two halves: each pair's episodes alternately, in their order."""
    first: list[int] = []
    second: list[int] = []
    for p in table.recorded():
        rows = table.rows(p).tolist()
        first += rows[0::2]
        second += rows[1::2]
    return np.array(sorted(first), dtype=np.int64), np.array(sorted(second), dtype=np.int64)


def candidates(table: PhaseTable, held: Pair) -> list[Schedule]:
    """Schedules from or to ``held`` whose every held pair has enough episodes in ``table``."""
    counts = {p: len(table.rows(p)) for p in table.recorded()}
    usable = {p for p, n in counts.items() if n >= MIN_EPISODES_PER_HALF}
    out = []
    for other in sorted(usable - {held}):
        for start, end in ((held, other), (other, held)):
            for switch in SWITCH_TIMES_S:
                if switch >= table.bins * table.bin_s:
                    continue
                s = Schedule(start, end, switch)
                if set(s.pairs(table)) <= usable:
                    out.append(s)
    return out


def _pair_words(p: Sequence[float]) -> str:
    return f"biceps {p[0]:g} / triceps {p[1]:g}"


def _result(
    held: Pair,
    *,
    offered: bool,
    gain: Estimate | None,
    reason: str,
    schedule: Schedule | None,
    episode: int | str | None,
    episode_is: str | None,
    method: str = METHOD,
    objective_gain: Estimate | None = None,
) -> dict[str, Any]:
    def interval(e: Estimate | None) -> dict[str, float] | None:
        return None if e is None else {"mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high}

    return {
        "offered": offered,
        "gain": interval(gain),
        "objective_gain": interval(objective_gain),
        "reason": reason,
        "held_pair": [held[0], held[1]],
        "n_effective": None if gain is None else gain.n_effective,
        "episode_most_different": episode,
        "episode_most_different_is": episode_is,
        "schedule": None if schedule is None else schedule.as_dict(),
        "method": method,
    }


def _most_different(table: PhaseTable, schedule: Schedule, held: Pair) -> tuple[Any, str]:
    """The recorded episode at the schedule's pair furthest from the held pair (its stored id
    when the episodes have ids, else its position in the table's episodes)."""
    far = max(set(schedule.pairs(table)), key=lambda p: abs(p[0] - held[0]) + abs(p[1] - held[1]))
    row = int(table.rows(far)[0])
    ident = table.ids[row]
    return (ident, "id") if ident is not None else (row, "position")


def not_valued(held_pair: Sequence[float], why: str) -> dict[str, Any]:
    """The ``dynamic`` entry when the recordings cannot be valued at all (``why``: the
    estimator's error)."""
    held = (float(held_pair[0]), float(held_pair[1]))
    reason = (
        f"Holding {_pair_words(held)}: changing thresholds during the task could not be "
        f"valued on these recordings ({why})."
    )
    return _result(
        held, offered=False, gain=None, reason=reason, schedule=None, episode=None,
        episode_is=None,
    )  # fmt: skip


def decide(
    table: PhaseTable,
    held_pair: Sequence[float],
    *,
    objective: PhaseTable | None = None,
    agree: str = AGREE,
    select: str = "lcb",
    split: bool = True,
) -> dict[str, Any]:
    """Whether to offer changing thresholds during the task instead of holding ``held_pair``.

    Returns the manifest's ``dynamic`` entry: ``offered``, ``gain`` (mean, ci_low,
    ci_high: the chosen schedule's gain over the held pair in mean clinical reward per
    transition, valued on the half it was not chosen on; None when nothing could be
    valued), ``reason`` (one sentence), ``held_pair``, ``n_effective``,
    ``episode_most_different`` (+ ``_is``: ``id`` or ``position``), ``schedule``
    (``[{from_s, pair}, ...]`` or None) and ``method``.

    ``objective``: the same episodes' ``models.ope.objective_table`` (the score the card
    ranks pairs by).  Given, the chosen change is valued on it too, on the same half
    (``objective_gain``), and offered only when it also does better there: by the lower
    end of that interval (``agree="lcb"``) or by its mean (``"mean"``).  A change the
    device's reward prefers but the card's objective does not is not offered (ADR 0029).

    ``select`` (``lcb`` shipped, or ``mean``) and ``split`` (True shipped: choose on one
    half, value on the other; False: both on every episode) exist to measure the choice
    (ADR 0027).
    """
    held = (float(held_pair[0]), float(held_pair[1]))
    hold_words = _pair_words(held)
    if select not in ("lcb", "mean"):
        raise ValueError(f"select must be 'lcb' or 'mean', got {select!r}")
    if agree not in ("lcb", "mean"):
        raise ValueError(f"agree must be 'lcb' or 'mean', got {agree!r}")
    if objective is not None and objective.pairs != table.pairs:
        raise ValueError("the objective table must hold the same episodes as the table")
    by_lcb = select == "lcb"
    if split:
        first, second = halves(table)
        chooser, value = table.subset(first), table.subset(second)
        obj_value = objective.subset(second) if objective is not None else None
    else:
        chooser = value = table
        obj_value = objective
    too_few = (
        f"Holding {hold_words}: too few episodes were recorded to value changing thresholds "
        f"during the task (at least {2 * MIN_EPISODES_PER_HALF} per pair are needed)."
    )
    if len(value.rows(held)) < MIN_EPISODES_PER_HALF or len(chooser.rows(held)) < (
        MIN_EPISODES_PER_HALF
    ):
        return _result(
            held, offered=False, gain=None, reason=too_few, schedule=None, episode=None,
            episode_is=None,
        )  # fmt: skip
    best: tuple[float, Schedule] | None = None
    for s in candidates(value, held):
        if not set(s.pairs(chooser)) <= {
            p for p in chooser.recorded() if len(chooser.rows(p)) >= MIN_EPISODES_PER_HALF
        }:
            continue
        e = estimate(chooser, s.pairs(chooser), held)
        low = e.ci_low if by_lcb else e.mean
        if best is None or low > best[0]:
            best = (low, s)
    if best is None:
        return _result(
            held, offered=False, gain=None, reason=too_few, schedule=None, episode=None,
            episode_is=None,
        )  # fmt: skip
    schedule = best[1]
    try:
        gain = estimate(value, schedule.pairs(value), held)
    except OPEError:
        return _result(
            held, offered=False, gain=None, reason=too_few, schedule=None, episode=None,
            episode_is=None,
        )  # fmt: skip
    obj_gain: Estimate | None = None
    if obj_value is not None:
        try:
            obj_gain = estimate(obj_value, schedule.pairs(obj_value), held)
        except OPEError:
            obj_gain = None
    episode, episode_is = _most_different(table, schedule, held)
    change = (
        f"starting at {_pair_words(schedule.start)} and moving to {_pair_words(schedule.end)} "
        f"from {schedule.switch_s:g} s"
    )
    numbers = (
        f"(gain {gain.mean:+.3f}, 95% interval {gain.ci_low:+.3f} to {gain.ci_high:+.3f}, "
        f"from {gain.n_effective:.0f} effective episodes)"
    )
    if obj_gain is not None:
        on_objective = (
            f"gain {obj_gain.mean:+.2f}, 95% interval {obj_gain.ci_low:+.2f} to "
            f"{obj_gain.ci_high:+.2f}"
        )
    reward_better = gain.ci_low > 0.0
    if objective is None:
        objective_better = True
    elif obj_gain is None:
        objective_better = False
    else:
        objective_better = (obj_gain.ci_low if agree == "lcb" else obj_gain.mean) > 0.0
    offered = reward_better and objective_better
    if offered:
        reason = (
            f"Changing thresholds during the task does better than holding {hold_words}: "
            f"{change} {numbers}"
            + (f"; on the score the pairs are ranked by, {on_objective}" if obj_gain else "")
            + "."
        )
    elif reward_better:
        reason = (
            f"Holding {hold_words} is as good as or better than changing thresholds during "
            f"the task: the best change found, {change}, does better on the device's reward "
            f"{numbers} but not surely on the score the pairs are ranked by"
            + (f" ({on_objective})" if obj_gain is not None else " (it could not be valued)")
            + "."
        )
    else:
        reason = (
            f"Holding {hold_words} is as good as or better than changing thresholds during "
            f"the task: the best change found, {change}, is not surely better {numbers}."
        )
    method = METHOD
    if (select, split) != ("lcb", True):  # a measuring variant (ADR 0027) says what it did
        method = (
            "time-stitched off-policy value (2 s bins) of in-support schedules; chosen by the "
            + ("lower 95% bound" if by_lcb else "mean")
            + (" on half of each pair's episodes, valued on the other half" if split else
               " and valued on every episode")
        )  # fmt: skip
    if objective is not None:
        method += "; offered only when the score the pairs are ranked by (10 s windows) also " + (
            "surely improves" if agree == "lcb" else "improves on average"
        )
    return _result(
        held, offered=offered, gain=gain, reason=reason, schedule=schedule, episode=episode,
        episode_is=episode_is, method=method, objective_gain=obj_gain,
    )  # fmt: skip


__all__ = [
    "AGREE",
    "METHOD",
    "SWITCH_TIMES_S",
    "Schedule",
    "candidates",
    "decide",
    "halves",
    "not_valued",
]
