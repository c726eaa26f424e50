"""The guard and the off-policy values against the simulator's truth (one patient and task).

``check_case`` records the paper grid for a simulated patient, values every fixed pair
and the guard's schedule off-policy (``models.ope``), lets the guard decide
(``models.guard``), and compares with the truth of ``models.ground_truth``: 20
common-random-number episodes per pair (``TRUTH_SEED``), the schedules run in closed loop
on the same user realisations.  It reports

* regret (``value_regret``: 0 = best fixed grid pair, 1 = median, negative = better than
  every fixed pair) of the held pair, of the guarded choice (the schedule when offered,
  else the held pair) and of the unguarded schedule;
* the oracle: the best schedule of the guard's family computed with the truth (stitched
  true-score bins choose the three most promising from or to the truly best pair, the
  closed loop values them); ``headroom = -regret(oracle)``;
* the guard's decision and whether it was right (offered: the schedule truly beats the
  held pair; not offered: it does not beat it by more than ``RIGHT_TOLERANCE``);
* for the value intervals: every fixed pair and a few schedules, estimated on the whole
  recording, against their true clinical value (the mean clinical reward of the truth's
  episodes, same bins): coverage, and the Spearman rank correlation of estimated against
  true clinical values and against true scores.

Used by ``bench/bench_guard.py`` and ``exotune validate --mqf``.  Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.ground_truth import TRUTH_EPISODES, TRUTH_SEED, TrueValues, true_sample_scores
from models.guard import AGREE, Schedule, candidates, decide
from models.objective import Objective
from models.ope import BIN_S, PhaseTable, bin_means, estimate, objective_table, phase_table
from models.rewards import RewardSpec
from models.simulator import (
    PatientProfile,
    SimulatedEpisode,
    paper_grid,
    simulate_closed_loop,
    simulate_episodes,
    true_score,
)
from models.stats import spearman

Pair = tuple[float, float]
#: Extra schedules (besides the guard's) whose intervals the coverage counts, per case.
COVERAGE_SCHEDULES = 4
#: A schedule not offered was a wrong call only if it was truly better by more than this
#: (regret units: the issue's tolerance for the guarded choice).
RIGHT_TOLERANCE = 0.05
#: Schedules the oracle runs in closed loop (the best by stitched truth).
ORACLE_TRIES = 3


@dataclass
class CaseCheck:
    profile: str
    task: str
    noise_seed: int
    held: Pair
    decision: dict[str, Any]
    regret_held: float
    regret_guarded: float
    regret_unguarded: float | None
    regret_oracle: float
    headroom: float
    true_gain: float | None  # true score of the schedule minus the held pair's
    right: bool
    covered: int = 0
    valued: int = 0
    rank_clinical: float = float("nan")
    rank_score: float = float("nan")
    oracle: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items()}


def _rank(a: np.ndarray, b: np.ndarray) -> float:
    r = spearman(a, b)
    return float("nan") if r is None else r


def _true_table(eps: list[SimulatedEpisode], bins: int, bin_s: float) -> PhaseTable:
    vals = np.stack([bin_means(e, true_sample_scores(e), bin_s, bins) for e in eps])
    return PhaseTable(bin_s, vals, tuple(e.pair for e in eps), tuple(None for _ in eps))


class _Truth:
    """Truth of one patient and task: fixed pairs from the paired episodes, schedules in
    closed loop (cached), on the true score and on the clinical reward."""

    def __init__(self, profile: PatientProfile, task: str, spec: RewardSpec, bins: int) -> None:
        self.profile, self.task, self.spec, self.bins = profile, task, spec, bins
        grid = paper_grid()
        eps = simulate_episodes(
            task, grid, profile=profile, episodes_per_pair=TRUTH_EPISODES, seed=TRUTH_SEED,
            paired=True,
        )  # fmt: skip
        self.values = TrueValues(profile, task)
        by: dict[Pair, list[float]] = {}
        for e in eps:
            by.setdefault(e.pair, []).append(true_score(e))
        self.values.values.update({p: float(np.mean(v)) for p, v in by.items()})
        self.clinical_table = phase_table(eps, spec, BIN_S)
        self.score_table = _true_table(eps, bins, BIN_S)
        self._loops: dict[Schedule, tuple[float, float]] = {}

    def fixed(self, p: Pair) -> tuple[float, float]:
        """(true score, true clinical value) of holding ``p``."""
        rows = self.clinical_table.rows(p)
        return self.values.values[p], float(self.clinical_table.values[rows, : self.bins].mean())

    def schedule(self, s: Schedule) -> tuple[float, float]:
        """(true score, true clinical value) of running ``s`` in closed loop."""
        if s not in self._loops:
            eps = simulate_closed_loop(
                self.task, s.policy(), profile=self.profile, episodes=TRUTH_EPISODES,
                seed=TRUTH_SEED,
            )  # fmt: skip
            tab = phase_table(eps, self.spec, BIN_S)
            self._loops[s] = (
                float(np.mean([true_score(e) for e in eps])),
                float(tab.values[:, : self.bins].mean()),
            )
        return self._loops[s]

    def regret(self, value: float) -> float:
        from models.ground_truth import value_regret

        return value_regret(self.values, paper_grid(), value)


def _oracle(truth: _Truth) -> tuple[float, dict[str, Any]]:
    grid = paper_grid()
    tab = truth.score_table
    best = max(grid, key=lambda p: truth.values.values[p])
    scored = [(estimate(tab, s.pairs(tab)).mean, s) for s in candidates(tab, best)]
    scored.sort(key=lambda x: -x[0])
    value, chosen = truth.values.values[best], None
    for _, s in scored[:ORACLE_TRIES]:
        v = truth.schedule(s)[0]
        if v > value:
            value, chosen = v, s
    return value, {
        "best_fixed": list(best),
        "schedule": None if chosen is None else chosen.as_dict(),
    }


def schedule_of(decision: dict[str, Any]) -> Schedule | None:
    """The schedule a ``decide`` answer names (None when it names none)."""
    sched = decision.get("schedule")
    if not sched:
        return None
    a, b = sched
    return Schedule(
        (float(a["pair"][0]), float(a["pair"][1])),
        (float(b["pair"][0]), float(b["pair"][1])),
        float(b["from_s"]),
    )


def score_decision(
    truth: TrueValues, grid: list[Pair], decision: dict[str, Any], regret_held: float
) -> dict[str, Any]:
    """A ``decide`` answer scored by the truth: regrets of the guarded choice (the schedule
    when offered, else the held pair, whose regret is ``regret_held``) and of the schedule
    unguarded, and whether the decision was right (``check_case``'s rule)."""
    from models.ground_truth import value_regret

    schedule = schedule_of(decision)
    if schedule is None:
        return {
            "offered": False, "regret_guarded": regret_held, "regret_unguarded": None,
            "right": True, "truly_better": None,
        }  # fmt: skip
    value = truth.closed_loop(schedule.policy())["mean"]
    assert value is not None
    r = value_regret(truth, grid, value)
    offered = bool(decision["offered"])
    better = r < regret_held
    right = better if offered else r >= regret_held - RIGHT_TOLERANCE
    return {
        "offered": offered,
        "regret_guarded": r if offered else regret_held,
        "regret_unguarded": r,
        "right": right,
        "truly_better": better,
    }


def check_case(
    profile: PatientProfile | str,
    task: str,
    *,
    noise_seed: int,
    episodes_per_pair: int = 10,
    select: str = "lcb",
    split: bool = True,
    agree: str | None = AGREE,
) -> CaseCheck:
    """One patient and task (module doc); the recording uses ``noise_seed``.

    ``agree``: how the default objective's ``objective_table`` must agree before the guard
    offers a change (``models.guard.decide``); None: the clinical reward alone."""
    from models.simulator import _profile

    prof = _profile(profile)
    spec = RewardSpec.make("clinical")
    grid = paper_grid()
    eps = simulate_episodes(
        task, grid, profile=prof, episodes_per_pair=episodes_per_pair, seed=noise_seed
    )
    table = phase_table(eps, spec, BIN_S)
    fixed = {p: estimate(table, [p] * table.bins) for p in grid}
    held = max(grid, key=lambda p: fixed[p].mean)
    objective = None if agree is None else objective_table(eps, Objective.make())
    decision = decide(
        table, held, objective=objective, agree=agree or AGREE, select=select, split=split
    )
    truth = _Truth(prof, task, spec, table.bins)
    held_true = truth.fixed(held)[0]
    schedule = schedule_of(decision)
    sched_true = truth.schedule(schedule)[0] if schedule is not None else None
    guarded = sched_true if decision["offered"] and sched_true is not None else held_true
    true_gain = None if sched_true is None else sched_true - held_true
    regret_held = truth.regret(held_true)
    regret_sched = None if sched_true is None else truth.regret(sched_true)
    if decision["offered"]:  # right when the schedule is truly better
        right = true_gain is not None and true_gain > 0
    else:  # right unless the schedule was better by more than the targets' tolerance
        right = regret_sched is None or regret_sched >= regret_held - RIGHT_TOLERANCE
    oracle_value, oracle = _oracle(truth)
    if sched_true is not None and sched_true > oracle_value:  # the guard's schedule did better
        oracle_value, oracle["schedule"] = sched_true, schedule.as_dict() if schedule else None
    # intervals: every fixed pair, the guard's schedule and a few others, on the whole recording
    policies: list[tuple[list[Pair], tuple[float, float]]] = [
        ([p] * table.bins, truth.fixed(p)) for p in grid
    ]
    others = candidates(table, held)
    rng = np.random.default_rng([noise_seed, len(prof.name)])
    extra = (
        [
            others[int(i)]
            for i in rng.choice(len(others), min(COVERAGE_SCHEDULES, len(others)), replace=False)
        ]
        if others
        else []
    )
    for s in ([schedule] if schedule is not None else []) + extra:
        policies.append((s.pairs(table), truth.schedule(s)))
    est = [estimate(table, seq) for seq, _ in policies]
    true_clin = np.array([t[1] for _, t in policies])
    true_sc = np.array([t[0] for _, t in policies])
    covered = sum(int(e.ci_low <= t <= e.ci_high) for e, t in zip(est, true_clin, strict=True))
    means = np.array([e.mean for e in est])
    return CaseCheck(
        profile=prof.name,
        task=task,
        noise_seed=noise_seed,
        held=held,
        decision=decision,
        regret_held=regret_held,
        regret_guarded=truth.regret(guarded),
        regret_unguarded=regret_sched,
        regret_oracle=truth.regret(oracle_value),
        headroom=-truth.regret(oracle_value),
        true_gain=true_gain,
        right=right,
        covered=covered,
        valued=len(est),
        rank_clinical=_rank(means, true_clin),
        rank_score=_rank(means, true_sc),
        oracle=oracle,
    )


def summarise(cases: list[CaseCheck]) -> dict[str, Any]:
    """The table's figures over cases (``bench/bench_guard.py``, ``exotune validate --mqf``)."""
    if not cases:
        return {}
    held = np.array([c.regret_held for c in cases])
    guarded = np.array([c.regret_guarded for c in cases])
    unguarded = np.array(
        [np.nan if c.regret_unguarded is None else c.regret_unguarded for c in cases]
    )
    offered = [c for c in cases if c.decision["offered"]]
    rich = [c for c in cases if c.headroom >= 0.3]
    return {
        "cases": len(cases),
        "regret_held_mean": float(held.mean()),
        "regret_guarded_mean": float(guarded.mean()),
        "regret_unguarded_mean": float(np.nanmean(unguarded))
        if np.isfinite(unguarded).any()
        else None,
        "guarded_minus_held_worst": float((guarded - held).max()),
        "offered": len(offered),
        "offered_truly_better": sum(1 for c in offered if (c.true_gain or 0) > 0),
        "decisions_right": sum(1 for c in cases if c.right),
        "headroom_mean": float(np.mean([c.headroom for c in cases])),
        "cases_headroom_ge_0.3": len(rich),
        # share of the headroom the guarded choice reaches: -regret(guarded) / headroom
        "recovered_share_headroom_ge_0.3": (
            float(np.mean([-c.regret_guarded / c.headroom for c in rich])) if rich else None
        ),
        "coverage": sum(c.covered for c in cases) / max(1, sum(c.valued for c in cases)),
        "rank_clinical_mean": float(np.nanmean([c.rank_clinical for c in cases])),
        "rank_score_mean": float(np.nanmean([c.rank_score for c in cases])),
    }


__all__ = ["CaseCheck", "check_case", "schedule_of", "score_decision", "summarise"]
