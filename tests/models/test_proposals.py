"""What to record next and when to stop (models/proposals.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from models import surrogate as S
from models.proposals import (
    MAX_COUNT,
    START_PAIRS,
    STOP_CONFIDENCE,
    STOP_REGRET,
    propose,
    space_filling,
)

PAPER = ((20, 50), (20, 50))
GRID = np.arange(20, 51, 5, dtype=float)
PAIRS = np.array([(b, t) for b in GRID for t in GRID])


@pytest.fixture(autouse=True)
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def peak(p: np.ndarray) -> np.ndarray:
    return 1.0 - ((p[:, 0] - 35) / 12) ** 2 - ((p[:, 1] - 25) / 12) ** 2


def as_pairs(result) -> list[tuple[int, int]]:
    return [(p.biceps_threshold, p.triceps_threshold) for p in result.proposals]


def test_zero_data_is_a_space_filling_start():
    r = propose([], [], ((10, 65), (10, 65)), 6, seed=3)
    got = as_pairs(r)
    assert len(got) == 6 == len(set(got))
    assert all(10 <= b <= 65 and 10 <= t <= 65 for b, t in got)
    assert all(isinstance(b, int) and isinstance(t, int) for b, t in got)
    # spread out: no two closer than a sixth of the box
    d = np.array(got, dtype=float)
    dist = np.sqrt(((d[:, None] - d[None]) ** 2).sum(-1)) + 1e3 * np.eye(6)
    assert dist.min() > 55 / 6
    assert r.best_so_far is None and not r.stop and r.method == "space-filling start"
    assert all(p.expected_improvement is None for p in r.proposals)
    assert as_pairs(propose([], [], ((10, 65), (10, 65)), 6, seed=3)) == got
    assert as_pairs(propose([], [], ((10, 65), (10, 65)), 6, seed=4)) != got


def test_count_and_bounds_are_checked():
    for bad in (0, MAX_COUNT + 1, 2.5, True):
        with pytest.raises(ValueError, match="count"):
            propose([], [], PAPER, bad)
    with pytest.raises(ValueError, match="outside the bounds"):
        propose([[60, 30]], [1.0], PAPER, 2)
    # a 2 x 2 box holds four pairs: never more, never twice
    assert sorted(as_pairs(propose([], [], ((30, 31), (40, 41)), 10))) == [
        (30, 40),
        (30, 41),
        (31, 40),
        (31, 41),
    ]
    assert len(space_filling(S.Bounds.parse(((30, 31), (40, 41))), 10, 0)) == 4


def test_random_bounds_are_respected_with_data():
    rng = np.random.default_rng(0)
    for _ in range(4):
        lo = rng.integers(0, 60, 2)
        hi = lo + rng.integers(3, 40, 2)
        bounds = ((int(lo[0]), int(hi[0])), (int(lo[1]), int(hi[1])))
        n = int(rng.integers(1, 12))
        pairs = np.stack([rng.integers(lo[j], hi[j] + 1, n) for j in range(2)], axis=1)
        r = propose(pairs, rng.normal(size=n), bounds, int(rng.integers(1, 11)), seed=1)
        got = as_pairs(r)
        assert len(got) == len(set(got)) >= 1
        for b, t in got:
            assert lo[0] <= b <= hi[0] and lo[1] <= t <= hi[1]
        assert lo[0] <= r.best_so_far.biceps_threshold <= hi[0]
        assert lo[1] <= r.best_so_far.triceps_threshold <= hi[1]


def test_deterministic_for_a_seed():
    rng = np.random.default_rng(1)
    pairs = rng.integers(20, 51, (15, 2)).astype(float)
    y = peak(pairs) + rng.normal(0, 0.2, 15)
    a = propose(pairs, y, PAPER, 5, seed=2)
    b = propose(pairs, y, PAPER, 5, seed=2)
    assert a.as_dict() == b.as_dict()


def test_full_grid_and_best_so_far_is_the_recommendation():
    rng = np.random.default_rng(2)
    pairs = np.repeat(PAIRS, 2, axis=0)
    y = peak(pairs) + rng.normal(0, 0.3, len(pairs))
    r = propose(pairs, y, PAPER, 4, seed=0)
    got = as_pairs(r)
    assert len(got) == 4 == len(set(got))
    assert all(isinstance(p.expected_improvement, float) for p in r.proposals)
    assert all(p.expected_improvement >= 0 and p.why for p in r.proposals)
    a = S.assess(S.fit_surrogate(pairs, y, PAPER), seed=0)
    assert (r.best_so_far.biceps_threshold, r.best_so_far.triceps_threshold) == a.recommended
    assert r.best_so_far.score == a.score
    assert r.confidence == a.confidence and r.delta == a.delta
    # the proposals go where the peak is, not to the far corners
    assert np.mean([abs(b - 35) + abs(t - 25) for b, t in got]) < 15


def test_recorded_pairs_may_be_proposed_again():
    # one pair, recorded many times, is much better than the rest: repeating near it pays
    # (START_PAIRS distinct pairs or more: the start design is done, the acquisition chooses)
    rim = [[20, 50], [50, 50], [20, 20], [50, 20], [35, 50], [35, 20], [20, 35], [50, 35]]
    pairs = np.array([[35, 25]] * 3 + rim, dtype=float)
    assert len(rim) + 1 >= START_PAIRS
    y = np.array([1.0, 1.1, 0.9] + [0.0] * len(rim))
    r = propose(pairs, y, PAPER, 10, seed=0)
    got = as_pairs(r)
    assert len(got) == len(set(got)) == 10
    assert any(abs(b - 35) <= 3 and abs(t - 25) <= 3 for b, t in got)


def test_stop_rule_on_a_peaked_and_on_a_flat_function():
    rng = np.random.default_rng(0)
    pairs = np.repeat(PAIRS, 4, axis=0)
    # peaked, well measured: the best is known
    r = propose(pairs, peak(pairs) + rng.normal(0, 0.1, len(pairs)), PAPER, 4, seed=0)
    assert r.stop and r.confidence >= STOP_CONFIDENCE and "probability" in r.stop_reason
    assert r.expected_regret < STOP_REGRET
    assert (r.best_so_far.biceps_threshold, r.best_so_far.triceps_threshold) == (35, 25)
    # peaked, three episodes: far from known
    few = PAIRS[[0, 24, 48]]
    r = propose(few, peak(few) + rng.normal(0, 0.1, 3), PAPER, 4, seed=0)
    assert not r.stop and "keep recording" in r.stop_reason
    assert r.expected_regret >= STOP_REGRET and f"{r.expected_regret:.0%}" in r.stop_reason
    # flat (noise only): with a relative delta nothing is ever "known" ...
    y = rng.normal(0, 0.1, len(pairs))
    r = propose(pairs, y, PAPER, 4, seed=0)
    assert not r.stop
    # ... with a clinically negligible difference set, recording more cannot matter
    r = propose(pairs, y, PAPER, 4, seed=0, min_delta=0.05)
    assert r.stop and "flat" in r.assessment.flags


def _bump(seed: int):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(22, 48, 2)
    width = rng.uniform(8, 14)

    def f(p: np.ndarray) -> np.ndarray:
        return np.exp(-(((np.atleast_2d(p) - centre) / width) ** 2).sum(axis=1) / 2)

    truth = f(S.Bounds.parse(PAPER).integer_grid())
    return f, truth, 0.4 * (truth.max() - np.median(truth)), rng


def _regret(f, truth, pair) -> float:
    return float(
        (truth.max() - f(np.array(pair, dtype=float))[0]) / (truth.max() - np.median(truth))
    )


@pytest.mark.slow
def test_adaptive_loop_beats_an_evenly_spread_lattice_at_the_same_budget():
    """20 episodes: 5 rounds of 4 proposals vs the 5 x 4 lattice of the 20..50 box."""
    adaptive, lattice = [], []
    for seed in range(6):
        f, truth, sd, rng = _bump(seed)
        pairs, y = np.zeros((0, 2)), np.zeros(0)
        while len(y) < 20:
            new = np.array(as_pairs(propose(pairs, y, PAPER, 4, seed=seed)), dtype=float)
            pairs = np.vstack([pairs, new])
            y = np.concatenate([y, f(new) + rng.normal(0, sd, len(new))])
        best = propose(pairs, y, PAPER, 4, seed=seed).best_so_far
        adaptive.append(_regret(f, truth, (best.biceps_threshold, best.triceps_threshold)))
        f, truth, sd, rng = _bump(seed)
        grid = np.array(
            [(b, t) for b in np.rint(np.linspace(20, 50, 5)) for t in np.linspace(20, 50, 4)]
        )
        a = S.assess(S.fit_surrogate(grid, f(grid) + rng.normal(0, sd, 20), PAPER))
        lattice.append(_regret(f, truth, a.recommended))
    print(f"mean regret: adaptive {np.mean(adaptive):.3f}, lattice {np.mean(lattice):.3f}")
    assert np.mean(adaptive) < np.mean(lattice)
    assert np.mean(adaptive) <= 0.15


def test_answer_is_plain_json():
    import json

    rng = np.random.default_rng(3)
    pairs = rng.integers(20, 51, (8, 2)).astype(float)
    r = propose(pairs, rng.normal(size=8), PAPER, 3, seed=0)
    d = json.loads(json.dumps(r.as_dict()))
    assert set(d) >= {"proposals", "best_so_far", "stop", "stop_reason"}
    assert set(d["proposals"][0]) == {
        "biceps_threshold",
        "triceps_threshold",
        "why",
        "expected_improvement",
    }
    assert set(d["best_so_far"]) == {"biceps_threshold", "triceps_threshold", "score"}
    assert set(d["best_so_far"]["score"]) == {"mean", "ci_low", "ci_high"}
    assert d["bounds"] == {"biceps": [20, 50], "triceps": [20, 50]}
    json.dumps(r.as_dict(with_assessment=True))


def test_stop_on_expected_regret_alone():
    # one episode a pair: the confidence is held at 0.6, so only the expected regret can stop
    rng = np.random.default_rng(5)
    pairs = PAIRS.copy()
    steep = 10.0 * peak(pairs)  # a peak far above the episode noise
    r = propose(pairs, steep + rng.normal(0, 0.1, len(pairs)), PAPER, 4, seed=0)
    assert r.confidence <= 0.6
    assert r.expected_regret < STOP_REGRET and r.stop and "expected to cost" in r.stop_reason
    # the same design on noise alone: stopping could cost as much as any pair
    r = propose(pairs, rng.normal(0, 0.1, len(pairs)), PAPER, 4, seed=0)
    assert r.expected_regret >= STOP_REGRET and not r.stop


def test_the_start_design_is_finished_before_the_surrogate_chooses():
    start = [tuple(map(int, p)) for p in space_filling(S.Bounds.parse(PAPER), START_PAIRS, 0)]
    first = as_pairs(propose([], [], PAPER, 2, seed=0))
    assert first == start[:2]
    # two of the start recorded: the rest of the start comes first, then the acquisition
    y = peak(np.array(first, dtype=float))
    r = propose(first, y, PAPER, START_PAIRS, seed=0)
    got = as_pairs(r)
    assert got[: START_PAIRS - 2] == start[2:]
    assert r.method == "qLogNEI" and "space-filling start" in r.proposals[0].why
    assert "space-filling" not in r.proposals[-1].why
    # every start pair recorded (in any order, other pairs too): the acquisition alone
    done = np.array(start + [(20, 20)], dtype=float)
    r = propose(done, peak(done), PAPER, 2, seed=0)
    assert all("space-filling" not in p.why for p in r.proposals)
