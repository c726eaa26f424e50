"""The off-policy value of schedules (models.ope), the guard (models.guard) and its check
against the simulator's truth (models.guard_check)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.episode_outcomes import compute
from models.ground_truth import true_sample_scores
from models.guard import Schedule, candidates, decide, halves
from models.objective import Objective
from models.ope import (
    OPEError,
    PhaseTable,
    estimate,
    objective_table,
    phase_table,
    schedule_pairs,
)
from models.rewards import RewardSpec
from models.simulator import simulate_closed_loop, simulate_episodes, true_score
from models.stats import t975

CLINICAL = RewardSpec.make("clinical")
#: a 3 x 3 block of the paper grid around the pairs the two patients below need
BLOCK = [(b, t) for b in (20.0, 25.0, 30.0) for t in (20.0, 25.0, 30.0)]


def _table(values: list[list[float]], pairs: list[tuple[float, float]]) -> PhaseTable:
    return PhaseTable(2.0, np.array(values, dtype=float), tuple(pairs), tuple([None] * len(pairs)))


def test_a_fixed_pair_is_valued_by_its_episodes_mean_with_the_t_interval():
    tab = _table(
        [[1.0, 3.0], [2.0, 4.0], [0.0, 0.0], [5.0, 5.0]], [(20, 20), (20, 20), (25, 25), (25, 25)]
    )
    e = estimate(tab, [(20.0, 20.0)] * 2)
    y = np.array([2.0, 3.0])  # each episode's mean over the bins
    assert e.mean == pytest.approx(2.5)
    half = t975(1) * y.std(ddof=1) / math.sqrt(2)
    assert (e.ci_low, e.ci_high) == pytest.approx((2.5 - half, 2.5 + half))
    assert e.n_effective == pytest.approx(2.0)


def test_a_schedule_stitches_bins_and_its_gain_cancels_shared_episodes():
    tab = _table(
        [[1.0, 3.0], [2.0, 4.0], [0.0, 6.0], [0.0, 8.0]], [(20, 20), (20, 20), (25, 25), (25, 25)]
    )
    seq = [(20.0, 20.0), (25.0, 25.0)]  # the first bin at (20, 20), the second at (25, 25)
    e = estimate(tab, seq)
    assert e.mean == pytest.approx((1.5 + 7.0) / 2)
    assert e.n_effective == pytest.approx(4.0)  # half the bins each from two episodes
    g = estimate(tab, seq, held=(20.0, 20.0))
    # gain: second bin of (25, 25) minus second bin of (20, 20), over two bins
    assert g.mean == pytest.approx((7.0 - 3.5) / 2)
    assert estimate(tab, [(20.0, 20.0)] * 2, held=(20.0, 20.0)).as_dict()["ci_low"] == 0.0
    with pytest.raises(OPEError, match="biceps 30 / triceps 30 has 0 episode"):
        estimate(tab, [(30.0, 30.0)] * 2)


def test_a_schedule_holds_the_devices_dwell_and_step_and_the_closed_loop_follows_it():
    seq = schedule_pairs((20.0, 30.0), (30.0, 20.0), 10.0, bins=10)
    assert seq[:5] == [(20.0, 30.0)] * 5
    assert seq[5:] == [(25.0, 25.0), (30.0, 20.0), (30.0, 20.0), (30.0, 20.0), (30.0, 20.0)]
    s = Schedule((20.0, 30.0), (30.0, 20.0), 10.0)
    (ep,) = simulate_closed_loop(
        "vertical", s.policy(), profile="typical", episodes=1, duration_s=20.0
    )
    held = ep.truth["thresholds_held"]
    k = np.floor((ep.time_s - ep.time_s[0]) / 2.0).astype(int)
    for b in range(10):
        assert {tuple(p) for p in held[k == b]} == {seq[b]}


def test_true_sample_scores_average_to_the_true_score():
    for ep in simulate_episodes(
        "horizontal", [(25.0, 30.0)], profile="spastic", episodes_per_pair=2
    ):
        assert true_sample_scores(ep).mean() == pytest.approx(true_score(ep), abs=1e-12)


def test_halves_split_every_pair_and_candidates_stay_in_support():
    eps = simulate_episodes("vertical", BLOCK[:4], episodes_per_pair=4, duration_s=16.0)
    tab = phase_table(eps, CLINICAL)
    first, second = halves(tab)
    assert sorted(first.tolist() + second.tolist()) == list(range(len(eps)))
    for p in tab.recorded():
        assert len(np.intersect1d(tab.rows(p), first)) == 2
    recorded = set(tab.recorded())
    cands = candidates(tab, (20.0, 20.0))
    assert cands and all(set(c.pairs(tab)) <= recorded for c in cands)
    assert all((20.0, 20.0) in (c.start, c.end) for c in cands)


def test_the_objective_table_scores_windows_with_the_cards_objective_on_the_same_rows():
    eps = simulate_episodes("vertical", BLOCK[:3], episodes_per_pair=2, duration_s=25.0)
    objective = Objective.make()
    tab, scored = phase_table(eps, CLINICAL), objective_table(eps, objective, window_s=10.0)
    assert (scored.pairs, scored.ids, scored.bins, scored.bin_s) == (
        tab.pairs, tab.ids, tab.bins, tab.bin_s,
    )  # fmt: skip
    assert tab.bins == 12  # 25 s: whole 2 s bins, windows 0-10, 10-20 and 20-25 s
    # one value per window, repeated over its five bins; the last window ends with the episode
    assert np.all(scored.values[:, :5] == scored.values[:, [0]])
    assert np.all(scored.values[:, 10:] == scored.values[:, [10]])
    # a window as long as the episode is the episode: its score is the card's score of it
    whole = objective_table(eps, objective, window_s=26.0)
    expected = objective.scores([o.metrics for o in compute(eps)])
    assert whole.values[:, 0] == pytest.approx(expected)
    with pytest.raises(ValueError, match="whole number of 2 s bins"):
        objective_table(eps, objective, window_s=5.0)


def test_the_guard_does_not_offer_a_change_the_ranking_score_does_not_back():
    # the clinical reward: (25, 25) far better than (20, 20) late in the task; the objective
    # says the opposite, so the change is valued on both and not offered
    pairs = [(20.0, 20.0)] * 8 + [(25.0, 25.0)] * 8
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.05, (16, 10))
    late = np.r_[np.zeros(5), np.ones(5)]
    reward = _table((noise + np.where(np.arange(16)[:, None] >= 8, late, 0.0)).tolist(), pairs)
    score = _table((noise - np.where(np.arange(16)[:, None] >= 8, late, 0.0)).tolist(), pairs)
    alone = decide(reward, (20.0, 20.0))
    assert alone["offered"] is True and alone["objective_gain"] is None
    both = decide(reward, (20.0, 20.0), objective=score)
    assert both["offered"] is False
    assert both["objective_gain"]["ci_high"] < 0 < both["gain"]["ci_low"]
    assert "does better on the device's reward" in both["reason"]
    assert "but not surely on the score the pairs are ranked by (gain -" in both["reason"]
    agreeing = decide(reward, (20.0, 20.0), objective=reward)
    assert agreeing["offered"] is True and agreeing["objective_gain"]["ci_low"] > 0
    with pytest.raises(ValueError, match="same episodes"):
        decide(reward, (20.0, 20.0), objective=_table(noise[:4].tolist(), pairs[:4]))


def _decision(profile: str, task: str, held: tuple[float, float] | None = None, seed: int = 1):
    """The guard as shipped (the clinical reward and the default objective) on 10 episodes
    of each BLOCK pair, holding ``held`` (None: the pair of highest mean clinical score)."""
    eps = simulate_episodes(task, BLOCK, profile=profile, episodes_per_pair=10, seed=seed)
    tab = phase_table(eps, CLINICAL)
    if held is None:
        fixed = {p: estimate(tab, [p] * tab.bins).mean for p in tab.recorded()}
        held = max(fixed, key=lambda p: fixed[p])
    return held, decide(tab, held, objective=objective_table(eps, Objective.make()))


def test_the_guard_offers_a_change_to_a_patient_whose_tone_rises_during_the_task():
    # rising-spasticity, horizontal, holding (20, 30), the pair best early in the task: later
    # the rising biceps tone makes a lower triceps threshold better. Over six recordings the
    # clinical reward backs a change in five, the card's score surely in one (3; ADR 0029;
    # in two, 3 and 4, with the objective of before ADR 0030)
    answers = [_decision("rising-spasticity", "horizontal", (20.0, 30.0), s) for s in range(1, 7)]
    offered = [(held, d) for held, d in answers if d["offered"]]
    assert len(offered) >= 1, [d["reason"] for _, d in answers]
    assert sum(d["gain"]["ci_low"] > 0 for _, d in answers) >= 4  # the reward backs most
    held, d = offered[0]
    assert d["schedule"][1]["pair"][1] < 30.0
    assert d["objective_gain"]["ci_low"] > 0
    assert d["gain"]["ci_low"] > 0 and d["gain"]["mean"] > d["gain"]["ci_low"]
    assert d["reason"].startswith("Changing thresholds during the task does better than holding")
    assert d["held_pair"] == list(held) and d["n_effective"] >= 5
    assert d["schedule"][0]["pair"] != d["schedule"][1]["pair"]
    assert (
        isinstance(d["episode_most_different"], int)
        and d["episode_most_different_is"] == "position"
    )


def test_the_guard_holds_the_pair_for_a_steady_patient():
    for seed in (2, 3):
        assert _decision("healthy-control", "vertical", seed=seed)[1]["offered"] is False
    held, d = _decision("healthy-control", "vertical")
    assert d["offered"] is False
    assert d["reason"].startswith(
        f"Holding biceps {held[0]:g} / triceps {held[1]:g} is as good as or better than "
        "changing thresholds during the task"
    )
    assert d["gain"] is not None and d["gain"]["ci_low"] <= 0


def test_the_guard_says_when_too_few_episodes_were_recorded():
    eps = simulate_episodes("vertical", BLOCK[:3], episodes_per_pair=2, duration_s=12.0)
    d = decide(phase_table(eps, CLINICAL), (20.0, 20.0))
    assert d["offered"] is False and d["gain"] is None
    assert "too few episodes were recorded" in d["reason"]


@pytest.mark.slow
def test_the_intervals_cover_the_true_value_on_a_small_population():
    """Coverage of the 95% intervals over the true clinical value, on a population used for
    nothing else (404): the bench measures 82-86% over 16-36 patient-tasks; 4 patient-tasks
    here (216 intervals, correlated within a case) must reach 75%."""
    from models.guard_check import check_case, summarise
    from models.simulator import sample_population

    cases = [
        check_case(p, task, noise_seed=5)
        for p in sample_population(2, 404)
        for task in ("vertical", "horizontal")
    ]
    s = summarise(cases)
    assert s["coverage"] >= 0.75
    assert s["rank_clinical_mean"] >= 0.6
    assert s["guarded_minus_held_worst"] <= 0.05


def test_a_decision_is_scored_by_the_closed_loop_truth():
    from models.ground_truth import TrueValues, regret, value_regret
    from models.guard_check import RIGHT_TOLERANCE, schedule_of, score_decision
    from models.simulator import PROFILES

    truth = TrueValues(PROFILES["typical"], "vertical", duration_s=16.0)
    grid = BLOCK
    held = (20.0, 20.0)
    decision = {
        "offered": True,
        "schedule": Schedule(held, (30.0, 30.0), 10.0).as_dict(),
    }
    s = schedule_of(decision)
    assert s == Schedule(held, (30.0, 30.0), 10.0)
    r_held = regret(truth, grid, held)
    out = score_decision(truth, grid, decision, r_held)
    value = truth.closed_loop(s.policy())["mean"]
    assert out["regret_unguarded"] == value_regret(truth, grid, value)
    assert out["regret_guarded"] == out["regret_unguarded"]  # offered: the schedule is taken
    assert out["right"] == out["truly_better"] == (out["regret_unguarded"] < r_held)
    held_out = score_decision(truth, grid, {**decision, "offered": False}, r_held)
    assert held_out["regret_guarded"] == r_held
    assert held_out["right"] == (out["regret_unguarded"] >= r_held - RIGHT_TOLERANCE)
    none = score_decision(truth, grid, {"offered": False, "schedule": None}, r_held)
    assert none == {
        "offered": False,
        "regret_guarded": r_held,
        "regret_unguarded": None,
        "right": True,
        "truly_better": None,
    }
