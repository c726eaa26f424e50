"""Tests of the device limits on the dynamic policy and its closed-loop value (models/policy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.ground_truth import TRUTH_EPISODES, TrueValues, closed_loop_value
from models.policy import (
    DEFAULT_DT_S,
    DEFAULT_MAX_STEP,
    DEFAULT_MIN_DWELL_S,
    HoldLimits,
    PolicyLimitError,
    ThresholdHold,
    hold_thresholds,
)
from models.simulator import PROFILES, sample_population, simulate_closed_loop, true_score

RANGE = {"biceps": [20.0, 50.0], "triceps": [25.0, 45.0]}
TOL = 1e-9


def _changes(held: np.ndarray) -> np.ndarray:
    """Indices of the states at which the held pair differs from the state before."""
    return np.flatnonzero(np.any(held[1:] != held[:-1], axis=1)) + 1


def _const(pair):
    return lambda s: np.tile(np.asarray(pair, dtype=np.float64), (len(s), 1))


def _bang(s: np.ndarray) -> np.ndarray:
    """A jumpy policy: low threshold for the dominant muscle, high for the other."""
    return np.where(s[:, [1]] >= s[:, [2]], [[20.0, 50.0]], [[50.0, 20.0]])


raw_sequences = st.integers(1, 300).flatmap(
    lambda n: st.lists(st.tuples(st.floats(-20, 120), st.floats(-20, 120)), min_size=n, max_size=n)
)


# ------------------------------------------------------------------ properties


@settings(max_examples=150, deadline=None)
@given(
    raw=raw_sequences,
    dt_s=st.sampled_from([0.01, 0.05, 0.1, 0.25, 1 / 30]),
    dwell_steps=st.floats(1.0, 60.0),
    max_step=st.floats(0.5, 40.0),
)
def test_never_two_changes_in_a_dwell_window_nor_a_step_above_max(raw, dt_s, dwell_steps, max_step):
    min_dwell_s = dwell_steps * dt_s
    held = hold_thresholds(
        np.array(raw), dt_s=dt_s, min_dwell_s=min_dwell_s, max_step=max_step, trained_range=RANGE
    )
    assert held.shape == (len(raw), 2)
    # inside the trained range
    assert np.all((held[:, 0] >= 20.0) & (held[:, 0] <= 50.0))
    assert np.all((held[:, 1] >= 25.0) & (held[:, 1] <= 45.0))
    # the first state sets the pair (clipped), a change at time 0
    np.testing.assert_array_equal(held[0], np.clip(raw[0], [20.0, 25.0], [50.0, 45.0]))
    times = np.concatenate([[0.0], _changes(held) * dt_s])
    assert np.all(np.diff(times) >= min_dwell_s - TOL), np.diff(times)
    # no step larger than max_step, per threshold
    assert np.all(np.abs(np.diff(held, axis=0)) <= max_step + 1e-9)


@settings(max_examples=100, deadline=None)
@given(raw=raw_sequences, dt_s=st.sampled_from([0.01, 0.05, 0.2]))
def test_no_dwell_and_no_step_limit_is_the_identity(raw, dt_s):
    r = np.array(raw)
    for max_step in (None, math.inf):
        held = hold_thresholds(r, dt_s=dt_s, min_dwell_s=0.0, max_step=max_step, trained_range=None)
        np.testing.assert_array_equal(held, np.clip(r, 0.0, 100.0))
    inside = np.clip(r, 0.0, 100.0)
    held = hold_thresholds(inside, dt_s=dt_s, min_dwell_s=0, max_step=None, trained_range=None)
    np.testing.assert_array_equal(held, inside)


@settings(max_examples=100, deadline=None)
@given(
    start=st.tuples(st.floats(0, 100), st.floats(0, 100)),
    goal=st.tuples(st.floats(0, 100), st.floats(0, 100)),
    dwell_steps=st.integers(0, 30),
    max_step=st.floats(1.0, 30.0),
)
def test_a_steady_answer_is_reached_in_the_fewest_changes(start, goal, dwell_steps, max_step):
    """Held still, the policy's answer is reached after ceil(distance / max_step) changes."""
    dt_s = 0.05
    need = max(math.ceil(abs(g - s) / max_step) for s, g in zip(start, goal, strict=True))
    n = 2 + (need + 1) * max(dwell_steps, 1)
    raw = np.array([start] + [goal] * (n - 1))
    held = hold_thresholds(
        raw, dt_s=dt_s, min_dwell_s=dwell_steps * dt_s, max_step=max_step, trained_range=None
    )
    np.testing.assert_array_equal(held[-1], goal)
    assert len(_changes(held)) == need
    # each change moves towards the answer, never past it
    for m in (0, 1):
        lo, hi = sorted((start[m], goal[m]))
        assert np.all((held[:, m] >= lo) & (held[:, m] <= hi))


def test_a_worked_example():
    # states 0.5 s apart, dwell 1 s, 5 units per change, range 20..50 / 25..45
    raw = np.array(
        [[30, 30], [45, 30], [45, 30], [45, 30], [45, 30], [45, 10], [45, 10], [45, 10]],
        dtype=float,
    )
    held = hold_thresholds(raw, dt_s=0.5, min_dwell_s=1.0, max_step=5.0, trained_range=RANGE)
    expected = [
        [30, 30],  # t=0: set
        [30, 30],  # t=0.5: within the dwell
        [35, 30],  # t=1.0: one step towards 45
        [35, 30],  # t=1.5: within the dwell
        [40, 30],  # t=2.0
        [40, 30],  # t=2.5
        [45, 25],  # t=3.0: biceps reaches 45, triceps 10 is clipped to 25: one step
        [45, 25],
    ]
    np.testing.assert_array_equal(held, np.array(expected, dtype=float))


def test_defaults_are_those_documented():
    assert (DEFAULT_DT_S, DEFAULT_MIN_DWELL_S, DEFAULT_MAX_STEP) == (0.05, 2.0, 5.0)
    raw = np.tile([[20.0, 20.0], [50.0, 50.0]], (100, 1))  # 10 s flipping every sample
    held = hold_thresholds(raw, trained_range=None)
    changes = _changes(held)
    assert np.all(np.diff(np.concatenate([[0], changes])) >= 40)  # 2 s at 0.05 s per state
    assert np.abs(np.diff(held, axis=0)).max() == 5.0


def test_the_batched_hold_is_the_sequence_hold_row_by_row():
    rng = np.random.default_rng(4)
    raw = rng.uniform(0, 100, (3, 200, 2))
    limits = HoldLimits.make(min_dwell_s=0.3, max_step=7.0, trained_range=RANGE)
    hold = ThresholdHold(limits, rows=3)
    batched = np.stack([hold(np.full(3, i * 0.05), raw[:, i]) for i in range(200)], axis=1)
    for j in range(3):
        alone = hold_thresholds(
            raw[j], dt_s=0.05, min_dwell_s=0.3, max_step=7.0, trained_range=RANGE
        )
        np.testing.assert_array_equal(batched[j], alone)
        assert hold.changes[j] == 1 + len(_changes(alone))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"min_dwell_s": -1.0}, "min_dwell_s"),
        ({"min_dwell_s": math.nan}, "min_dwell_s"),
        ({"min_dwell_s": math.inf}, "min_dwell_s"),
        ({"min_dwell_s": 0.01}, "min_dwell_s"),  # shorter than one state interval
        ({"min_dwell_s": "2"}, "min_dwell_s"),
        ({"max_step": 0.0}, "max_step"),
        ({"max_step": -5.0}, "max_step"),
        ({"max_step": math.nan}, "max_step"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": math.inf}, "dt_s"),
        ({"trained_range": {"biceps": [50, 20], "triceps": [20, 50]}}, "trained_range"),
        ({"trained_range": {"biceps": [20, 50]}}, "trained_range"),
        ({"trained_range": {"biceps": [20, math.nan], "triceps": [20, 50]}}, "trained_range"),
    ],
)
def test_bad_limits_name_the_parameter(kwargs, field):
    args = {"trained_range": None, **kwargs}
    with pytest.raises(PolicyLimitError) as err:
        hold_thresholds(np.array([[30.0, 30.0]]), **args)
    assert err.value.field == field and field in str(err.value)


def test_bad_raw_answers_are_refused():
    with pytest.raises(ValueError, match=r"\[n, 2\]"):
        hold_thresholds(np.zeros((4, 3)), trained_range=None)
    with pytest.raises(ValueError, match="NaN"):
        hold_thresholds(np.array([[30.0, np.nan]]), trained_range=None)


# ------------------------------------------------------------------ closed-loop value


def test_a_policy_that_always_answers_one_pair_has_that_pairs_true_value():
    profile = sample_population(1, 17)[0]
    truth = TrueValues(profile, "vertical")
    pair = (30.0, 35.0)
    value = closed_loop_value(_const(pair), profile, "vertical")
    assert value["mean"] == truth.of([pair])[pair]
    assert value["ci_low"] < value["mean"] < value["ci_high"]
    # and with the limits off, and outside-range answers clipped into the trained range
    same = closed_loop_value(
        _const((10.0, 35.0)),
        profile,
        "vertical",
        min_dwell_s=0.0,
        max_step=None,
        trained_range={"biceps": [30.0, 50.0], "triceps": [20.0, 50.0]},
    )
    assert same == value


def test_the_closed_loop_value_is_the_mean_true_score_of_its_episodes():
    profile = PROFILES["spastic"]
    value = closed_loop_value(_bang, profile, "horizontal", episodes=4, duration_s=10.0, seed=5)
    eps = simulate_closed_loop(
        "horizontal", _bang, profile=profile, episodes=4, duration_s=10.0, seed=5
    )
    scores = [true_score(e) for e in eps]
    assert value["mean"] == pytest.approx(float(np.mean(scores)), abs=1e-12)
    half = value["ci_high"] - value["mean"]
    assert half == pytest.approx(3.1824 * np.std(scores, ddof=1) / 2.0, rel=1e-4)  # t(0.975, 3)
    assert TRUTH_EPISODES == 20


def test_the_limits_change_the_closed_loop_and_its_value():
    profile = PROFILES["typical"]
    free = simulate_closed_loop(
        "vertical",
        _bang,
        profile=profile,
        episodes=2,
        duration_s=20.0,
        min_dwell_s=0.0,
        max_step=None,
    )
    held = simulate_closed_loop("vertical", _bang, profile=profile, episodes=2, duration_s=20.0)
    for f, h in zip(free, held, strict=True):
        assert f.truth["threshold_changes"] > 3 * h.truth["threshold_changes"]
        assert h.truth["threshold_changes"] <= 1 + 20.0 / DEFAULT_MIN_DWELL_S
    assert [true_score(e) for e in free] != [true_score(e) for e in held]


def test_closed_loop_value_refuses_bad_limits():
    with pytest.raises(PolicyLimitError) as err:
        closed_loop_value(_bang, PROFILES["typical"], "vertical", episodes=1, max_step=0.0)
    assert err.value.field == "max_step"
    with pytest.raises(PolicyLimitError) as err:
        closed_loop_value(_bang, PROFILES["typical"], "vertical", episodes=1, dt_s=-0.05)
    assert err.value.field == "dt_s"
