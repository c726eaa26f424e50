"""Tests of the MyoPro 2 simulator (models/simulator.py)."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import simulator as sim
from models.episode import Episode
from models.simulator import (
    DEG_PER_S_PER_SPEED,
    PROFILES,
    PatientProfile,
    SimulatedEpisode,
    device_speed,
    paper_grid,
    simulate_episode,
    simulate_episodes,
)

DATA_ARRAYS = ("time_s", "angle_deg", "biceps_effort", "triceps_effort")


def _mean(eps, fn):
    return float(np.mean([fn(e) for e in eps]))


def _same(a: SimulatedEpisode, b: SimulatedEpisode) -> None:
    for name in DATA_ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.truth["target_angle_deg"], b.truth["target_angle_deg"])
    np.testing.assert_array_equal(a.truth["hold_mask"], b.truth["hold_mask"])
    assert a.truth["unintended_motion_deg"] == b.truth["unintended_motion_deg"]


# ------------------------------------------------------------------ grid and API


def test_paper_grid_is_20_to_50_step_5():
    grid = paper_grid()
    assert len(grid) == 49
    assert len(set(grid)) == 49
    values = sorted({b for b, _ in grid})
    assert values == [20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0]
    assert sorted({t for _, t in grid}) == values


def test_batch_order_index_and_metadata():
    eps = simulate_episodes(
        ["vertical", "horizontal"], [(20, 25), (40, 30)], episodes_per_pair=3, seed=1
    )
    assert len(eps) == 12
    assert [e.index for e in eps] == list(range(12))
    assert [e.task for e in eps] == ["vertical"] * 6 + ["horizontal"] * 6
    assert [(e.biceps_threshold, e.triceps_threshold) for e in eps[:6]] == [(20.0, 25.0)] * 3 + [
        (40.0, 30.0)
    ] * 3
    assert [e.truth["repeat"] for e in eps[:6]] == [0, 1, 2, 0, 1, 2]
    assert all(e.biceps_gain == 1.0 and e.triceps_gain == 1.0 for e in eps)


# ------------------------------------------------------------------ determinism


def test_same_seed_same_arrays_other_seed_other_arrays():
    a = simulate_episodes("vertical", [(25, 30)], episodes_per_pair=2, seed=5)
    b = simulate_episodes("vertical", [(25, 30)], episodes_per_pair=2, seed=5)
    c = simulate_episodes("vertical", [(25, 30)], episodes_per_pair=2, seed=6)
    for x, y in zip(a, b, strict=True):
        _same(x, y)
    assert not np.array_equal(a[0].biceps_effort, c[0].biceps_effort)
    # repeats of one pair differ (trial-to-trial variability)
    assert not np.array_equal(a[0].truth["target_angle_deg"], a[1].truth["target_angle_deg"])


def test_episode_is_the_same_alone_or_in_a_batch():
    batch = simulate_episodes(
        ["vertical", "horizontal", "custom"],
        paper_grid()[:5],
        episodes_per_pair=3,
        seed=11,
        jitter_s=0.003,
    )
    picked = [
        e
        for e in batch
        if e.task == "horizontal" and e.biceps_threshold == 20 and e.triceps_threshold == 40
    ]
    assert len(picked) == 3
    alone = simulate_episode("horizontal", 20, 40, seed=11, repeat=2, jitter_s=0.003)
    _same(picked[2], alone)
    smaller = simulate_episodes(
        "horizontal", [(20, 40)], episodes_per_pair=3, seed=11, jitter_s=0.003
    )
    _same(picked[2], smaller[2])


def test_paired_gives_every_pair_the_same_user():
    a = simulate_episode("vertical", 20, 20, seed=3, paired=True)
    b = simulate_episode("vertical", 50, 45, seed=3, paired=True)
    np.testing.assert_array_equal(a.truth["target_angle_deg"], b.truth["target_angle_deg"])
    assert not np.array_equal(a.angle_deg, b.angle_deg)
    c = simulate_episode("vertical", 50, 45, seed=3)
    assert not np.array_equal(b.truth["target_angle_deg"], c.truth["target_angle_deg"])


# ------------------------------------------------------------------ ranges


@pytest.mark.parametrize("task", ["vertical", "horizontal", "custom", "Clinic reach 3"])
def test_ranges_and_sampling(task):
    eps = simulate_episodes(
        task, [(20, 20), (50, 50), (35, 25)], episodes_per_pair=2, seed=2, duration_s=30.0
    )
    for e in eps:
        assert e.task == task
        assert e.samples == 600
        for name in DATA_ARRAYS:
            arr = getattr(e, name)
            assert arr.dtype == np.float64 and arr.shape == (600,)
            assert np.all(np.isfinite(arr))
        assert e.time_s[0] == 0.0
        assert np.all(np.diff(e.time_s) > 0)
        np.testing.assert_allclose(np.diff(e.time_s), 0.05)
        assert e.angle_deg.min() >= 0.0 and e.angle_deg.max() <= 135.0
        for eff in (e.biceps_effort, e.triceps_effort):
            assert eff.min() >= 0.0 and eff.max() <= 100.0
            np.testing.assert_array_equal(eff, np.round(eff))
            assert not np.any(np.signbit(eff))  # no -0.0 in exports
        assert np.ptp(e.angle_deg) > 20.0  # the user does move


def test_time_jitter_keeps_time_strictly_increasing():
    e = simulate_episode("vertical", 30, 30, seed=4, rate_hz=20.0, jitter_s=0.01)
    dt = np.diff(e.time_s)
    assert e.time_s[0] == 0.0 and np.all(dt > 0)
    assert dt.std() > 0.005
    assert abs(float(np.median(dt)) - 0.05) < 0.003
    assert e.samples == 800
    e2 = simulate_episode("vertical", 30, 30, seed=4, duration_s=12.5, rate_hz=8.0)
    assert e2.samples == 100


def test_gains_scale_efforts():
    base = PROFILES["typical"]
    boosted = dataclasses.replace(base, name="typical-g2", triceps_gain=2.0)
    a = simulate_episodes("horizontal", [(30, 30)], profile=base, episodes_per_pair=4, seed=9)
    b = simulate_episodes("horizontal", [(30, 30)], profile=boosted, episodes_per_pair=4, seed=9)
    assert all(e.triceps_gain == 2.0 for e in b)
    # gain scales tone, noise and drive alike: resting triceps effort roughly doubles
    rest_a = _mean(a, lambda e: np.median(e.triceps_effort[e.truth["hold_mask"]]))
    rest_b = _mean(b, lambda e: np.median(e.triceps_effort[e.truth["hold_mask"]]))
    assert 1.6 < rest_b / rest_a < 2.4
    with pytest.raises(ValueError):
        dataclasses.replace(base, biceps_gain=25.0)


# ------------------------------------------------------------------ device law


def _reconstruct(e: SimulatedEpisode, k_p: float) -> np.ndarray:
    """The documented law, written out independently of the simulator's code."""
    eb, et = e.biceps_effort[:-1], e.triceps_effort[:-1]
    bic = eb >= et
    de = np.where(bic, eb - et, et - eb)
    th = np.where(bic, e.biceps_threshold, e.triceps_threshold)
    speed = np.where(de > th, np.minimum(k_p * de, 100.0), 0.0)
    step = np.where(bic, 1.0, -1.0) * speed * DEG_PER_S_PER_SPEED * np.diff(e.time_s)
    return np.clip(e.angle_deg[:-1] + step, 0.0, 135.0)


@pytest.mark.parametrize("k_p", [2.0, 1.0])
def test_device_law_holds_on_the_output_samples(k_p):
    eps = simulate_episodes(
        ["vertical", "horizontal"],
        [(20, 20), (35, 25), (50, 50)],
        profile="spastic",
        episodes_per_pair=2,
        seed=8,
        jitter_s=0.003,
        k_p=k_p,
    )
    moved_any = idle_any = 0
    for e in eps:
        assert e.truth["k_p"] == k_p
        np.testing.assert_allclose(e.angle_deg[1:], _reconstruct(e, k_p), rtol=0, atol=1e-9)
        eb, et = e.biceps_effort[:-1], e.triceps_effort[:-1]
        bic = eb >= et
        de = np.abs(eb - et)
        th = np.where(bic, e.biceps_threshold, e.triceps_threshold)
        d_angle = np.diff(e.angle_deg)
        idle = de <= th
        assert np.all(d_angle[idle] == 0.0)
        a0 = e.angle_deg[:-1]
        flex = ~idle & bic & (a0 < 135.0)
        ext = ~idle & ~bic & (a0 > 0.0)
        assert np.all(d_angle[flex] > 0.0)
        assert np.all(d_angle[ext] < 0.0)
        moved_any += int(flex.sum() + ext.sum())
        idle_any += int(idle.sum())
    assert moved_any > 100 and idle_any > 100


def test_device_speed_examples():
    np.testing.assert_array_equal(
        device_speed([30, 10, 70, 20, 0], [10, 35, 5, 20, 100], 20, 20, k_p=2.0),
        [0.0, -50.0, 100.0, 0.0, -100.0],
    )  # dE == threshold does not move; tie is biceps-dominant; cap at 100
    assert float(device_speed(45, 10, 30, 50, k_p=2.0)) == 70.0
    assert float(device_speed(10, 45, 30, 50, k_p=2.0)) == 0.0


@settings(max_examples=200, deadline=None)
@given(
    eb=st.integers(0, 100),
    et=st.integers(0, 100),
    thb=st.integers(0, 100),
    tht=st.integers(0, 100),
    kp=st.floats(0.1, 10.0),
)
def test_device_speed_properties(eb, et, thb, tht, kp):
    s = float(device_speed(eb, et, thb, tht, k_p=kp))
    assert -100.0 <= s <= 100.0
    if eb >= et:
        assert s >= 0.0
        assert (s > 0.0) == (eb - et > thb)
    else:
        assert s <= 0.0
        assert (s < 0.0) == (et - eb > tht)


# ------------------------------------------------------------------ thresholds matter


def test_higher_biceps_threshold_needs_more_biceps_effort_on_vertical():
    low = simulate_episodes("vertical", [(20, 25)], episodes_per_pair=10, seed=21)
    high = simulate_episodes("vertical", [(50, 25)], episodes_per_pair=10, seed=21)
    eb_low = _mean(low, lambda e: e.biceps_effort.mean())
    eb_high = _mean(high, lambda e: e.biceps_effort.mean())
    assert eb_high > eb_low + 5.0
    # movement is harder: more tracking error
    assert _mean(high, lambda e: e.truth["tracking_rmse_deg"]) > _mean(
        low, lambda e: e.truth["tracking_rmse_deg"]
    )


def test_triceps_threshold_above_reach_loses_range_of_motion():
    low = simulate_episodes("vertical", [(25, 20)], episodes_per_pair=10, seed=22)
    high = simulate_episodes("vertical", [(25, 50)], episodes_per_pair=10, seed=22)
    # extension (lowering) fails more often: the arm stays higher, tracking error grows
    assert (
        _mean(high, lambda e: e.angle_deg.mean()) > _mean(low, lambda e: e.angle_deg.mean()) + 10.0
    )
    assert _mean(high, lambda e: e.truth["tracking_rmse_deg"]) > 2 * _mean(
        low, lambda e: e.truth["tracking_rmse_deg"]
    )
    assert (
        _mean(high, lambda e: e.triceps_effort.mean())
        > _mean(low, lambda e: e.triceps_effort.mean()) + 10.0
    )


def test_lower_thresholds_cause_more_unintended_motion():
    for task in ("horizontal", "vertical"):
        low = simulate_episodes(task, [(20, 20)], profile="spastic", episodes_per_pair=10, seed=23)
        high = simulate_episodes(task, [(50, 50)], profile="spastic", episodes_per_pair=10, seed=23)
        u_low = _mean(low, lambda e: e.truth["unintended_motion_deg"])
        u_high = _mean(high, lambda e: e.truth["unintended_motion_deg"])
        assert u_low > 2.0 and u_low > 3 * u_high, (task, u_low, u_high)
    low = simulate_episodes("horizontal", [(20, 20)], episodes_per_pair=10, seed=23)
    high = simulate_episodes("horizontal", [(50, 50)], episodes_per_pair=10, seed=23)
    u_low = _mean(low, lambda e: e.truth["unintended_motion_deg"])
    u_high = _mean(high, lambda e: e.truth["unintended_motion_deg"])
    assert u_low > 3.0 and u_high < 0.5 * u_low


def test_typical_horizontal_triceps_sweet_spot_near_25():
    """Triceps 20 drifts while holding the can; 40 costs triceps effort; 25 does neither much."""
    res = {}
    for t in (20, 25, 40):
        eps = simulate_episodes("horizontal", [(20, t)], episodes_per_pair=10, seed=24, paired=True)
        res[t] = (
            _mean(eps, lambda e: e.truth["unintended_motion_deg"]),
            _mean(eps, lambda e: e.triceps_effort.mean()),
        )
    assert res[20][0] > res[25][0] + 3.0
    assert res[40][1] > res[25][1] + 2.0


# ------------------------------------------------------------------ profiles


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_each_profile_runs(name):
    p = PROFILES[name]
    assert isinstance(p, PatientProfile) and p.name == name and p.description
    eps = simulate_episodes(
        ["vertical", "horizontal", "custom"], [(25, 25)], profile=name, episodes_per_pair=2, seed=1
    )
    assert len(eps) == 6
    for e in eps:
        assert e.truth["profile"] == name
        assert np.ptp(e.angle_deg) > 20.0
        assert np.isfinite(e.truth["tracking_rmse_deg"]) and e.truth["tracking_rmse_deg"] < 60.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.tone_biceps = 0.0  # type: ignore[misc]


def test_required_profiles_exist_and_unknown_is_rejected():
    assert {"typical", "weak-triceps", "spastic", "fatigue-prone", "healthy-control"} <= set(
        PROFILES
    )
    with pytest.raises(ValueError, match="unknown profile"):
        simulate_episode("vertical", 20, 20, profile="nope")


def test_profiles_differ_the_way_they_say():
    def run(profile, task, pair, n=8):
        return simulate_episodes(task, [pair], profile=profile, episodes_per_pair=n, seed=31)

    # spastic: unintended flexion while holding at a low biceps threshold
    u = {
        p: _mean(run(p, "vertical", (20, 30)), lambda e: e.truth["unintended_motion_deg"])
        for p in ("typical", "spastic")
    }
    assert u["spastic"] > u["typical"] + 3.0
    # weak triceps: a high triceps threshold blocks extension
    r = {
        p: _mean(run(p, "horizontal", (20, 50)), lambda e: e.truth["tracking_rmse_deg"])
        for p in ("typical", "weak-triceps")
    }
    assert r["weak-triceps"] > r["typical"] + 4.0
    # healthy control tracks best
    h = _mean(run("healthy-control", "vertical", (30, 30)), lambda e: e.truth["tracking_rmse_deg"])
    t = _mean(run("typical", "vertical", (30, 30)), lambda e: e.truth["tracking_rmse_deg"])
    assert h < t

    # fatigue-prone: tracking gets worse over the episode, peak effort falls
    def halves(eps):
        n = eps[0].samples
        err = [np.abs(e.angle_deg - e.truth["target_angle_deg"]) for e in eps]
        first = np.mean([x[: n // 4].mean() for x in err])
        last = np.mean([x[-n // 4 :].mean() for x in err])
        peak_first = np.mean([np.percentile(e.triceps_effort[: n // 4], 95) for e in eps])
        peak_last = np.mean([np.percentile(e.triceps_effort[-n // 4 :], 95) for e in eps])
        return last - first, peak_first - peak_last

    f_err, f_peak = halves(run("fatigue-prone", "vertical", (40, 40)))
    t_err, t_peak = halves(run("typical", "vertical", (40, 40)))
    assert f_err > t_err + 10.0
    assert f_peak > t_peak + 5.0


# ------------------------------------------------------------------ truth


def test_truth_is_separate_from_the_data():
    e = simulate_episode("vertical", 25, 25, seed=12)
    assert {"target_angle_deg", "hold_mask", "unintended_motion_deg", "tracking_rmse_deg"} <= set(
        e.truth
    )
    tgt, hold = e.truth["target_angle_deg"], e.truth["hold_mask"]
    assert tgt.shape == hold.shape == e.angle_deg.shape and hold.dtype == bool
    assert 0.05 < hold.mean() < 0.8
    assert (
        isinstance(e.truth["unintended_motion_deg"], float)
        and e.truth["unintended_motion_deg"] >= 0.0
    )
    rmse = float(np.sqrt(np.mean((e.angle_deg - tgt) ** 2)))
    assert e.truth["tracking_rmse_deg"] == pytest.approx(rmse)
    moved = np.abs(np.diff(e.angle_deg))
    assert e.truth["unintended_motion_deg"] == pytest.approx(float(moved[hold[:-1]].sum()))
    # the target is not the angle, and no data array shares memory with a truth array
    assert not np.array_equal(tgt, e.angle_deg)
    for name in DATA_ARRAYS:
        for v in e.truth.values():
            if isinstance(v, np.ndarray):
                assert not np.shares_memory(getattr(e, name), v)
    # a simulated episode is an Episode plus the truth, and nothing else
    field_names = {f.name for f in dataclasses.fields(SimulatedEpisode)}
    assert field_names - {f.name for f in dataclasses.fields(Episode)} == {"truth"}


def test_is_an_episode():
    e = simulate_episode("horizontal", 20, 25, seed=13)
    assert isinstance(e, Episode)
    assert e.samples == 800 and e.duration_s == pytest.approx(39.95)
    assert e.sample_rate_hz == pytest.approx(20.0)
    assert e.time_s[0] == 0.0 and e.channels == {} and e.flags == []


def test_simulator_does_not_import_backend():
    src = inspect.getsource(sim)
    assert "import backend" not in src and "from backend" not in src


# ------------------------------------------------------------------ closed loop


def _constant(pair):
    calls = []

    def policy(states):
        calls.append(states.shape)
        return np.tile(np.asarray(pair, dtype=np.float64), (len(states), 1))

    return policy, calls


@pytest.mark.parametrize(
    ("task", "profile", "jitter_s"),
    [
        ("vertical", "typical", 0.0),
        ("horizontal", "spastic", 0.003),
        ("custom", "weak-triceps", 0.0),
    ],
)
def test_a_constant_controller_reproduces_the_fixed_pair_episodes(task, profile, jitter_s):
    policy, calls = _constant((35.0, 25.0))
    loop = sim.simulate_closed_loop(
        task, policy, profile=profile, episodes=3, duration_s=15.0, seed=21, jitter_s=jitter_s
    )
    fixed = simulate_episodes(
        task,
        [(35, 25)],
        profile=profile,
        episodes_per_pair=3,
        duration_s=15.0,
        seed=21,
        jitter_s=jitter_s,
        paired=True,
    )
    assert calls == [(3, 3)] * 300  # asked at every sample, all episodes at once
    for a, b in zip(loop, fixed, strict=True):
        _same(a, b)
        assert (a.biceps_threshold, a.triceps_threshold) == (35.0, 25.0)
        assert a.truth["threshold_changes"] == 1
        np.testing.assert_array_equal(a.truth["thresholds_held"], np.tile([35.0, 25.0], (300, 1)))
        for k, v in b.truth.items():
            np.testing.assert_array_equal(np.asarray(a.truth[k]), np.asarray(v), err_msg=k)
        assert sim.true_score(a) == sim.true_score(b)


def _bang(states):
    return np.where(states[:, [1]] >= states[:, [2]], [[20.0, 50.0]], [[50.0, 20.0]])


def test_closed_loop_thresholds_are_held_and_drive_the_device():
    from models.policy import hold_thresholds

    eps = sim.simulate_closed_loop(
        "vertical",
        _bang,
        profile="spastic",
        episodes=3,
        duration_s=20.0,
        seed=4,
        jitter_s=0.003,
        min_dwell_s=1.5,
        max_step=10.0,
        trained_range={"biceps": [20.0, 45.0], "triceps": [25.0, 50.0]},
    )
    for e in eps:
        held, raw = e.truth["thresholds_held"], e.truth["thresholds_raw"]
        states = np.stack([e.angle_deg, e.biceps_effort, e.triceps_effort], axis=1)
        np.testing.assert_array_equal(raw, _bang(states))  # the controller saw each sample's state
        changed = np.flatnonzero(np.any(held[1:] != held[:-1], axis=1)) + 1
        assert len(changed) >= 5
        assert e.truth["threshold_changes"] == 1 + len(changed)
        assert np.all(np.diff(e.time_s[np.concatenate([[0], changed])]) >= 1.5 - 1e-9)
        assert np.abs(np.diff(held, axis=0)).max() <= 10.0
        assert held[:, 0].min() >= 20.0 and held[:, 0].max() <= 45.0
        assert held[:, 1].min() >= 25.0 and held[:, 1].max() <= 50.0
        assert (e.biceps_threshold, e.triceps_threshold) == tuple(held[0])
        # the device law with each sample's held pair reproduces the angle
        eb, et = e.biceps_effort[:-1], e.triceps_effort[:-1]
        expect = sim.device_step(
            e.angle_deg[:-1], eb, et, held[:-1, 0], held[:-1, 1], np.diff(e.time_s)
        )
        np.testing.assert_array_equal(e.angle_deg[1:], expect)
    # with a regular clock the simulator's hold is hold_thresholds on the raw answers
    e = sim.simulate_closed_loop("horizontal", _bang, episodes=1, duration_s=10.0, seed=2)[0]
    np.testing.assert_array_equal(
        e.truth["thresholds_held"], hold_thresholds(e.truth["thresholds_raw"], trained_range=None)
    )


def test_closed_loop_bad_arguments():
    with pytest.raises(ValueError, match="callable"):
        sim.simulate_closed_loop("vertical", (20, 20), episodes=1)
    with pytest.raises(ValueError, match=r"\[2, 2\]"):
        sim.simulate_closed_loop("vertical", lambda s: np.zeros((len(s), 3)), episodes=2)
    with pytest.raises(ValueError, match="NaN"):
        sim.simulate_closed_loop("vertical", lambda s: np.full((len(s), 2), np.nan), episodes=1)
    with pytest.raises(ValueError, match="episodes"):
        sim.simulate_closed_loop("vertical", _bang, episodes=-1)
    assert sim.simulate_closed_loop("vertical", _bang, episodes=0) == []


# ------------------------------------------------------------------ demo size


def test_demo_size_batch_runs():
    eps = simulate_episodes(["vertical", "horizontal"], paper_grid(), episodes_per_pair=10, seed=0)
    assert len(eps) == 980
    assert sum(e.samples for e in eps) == 784_000
    assert len({(e.task, e.biceps_threshold, e.triceps_threshold) for e in eps}) == 98
    assert all(e.angle_deg.shape == (800,) for e in eps)


def test_bad_arguments():
    for bad in ((120.0, 20.0), (20.0, -1.0)):
        said = rf"thresholds \({bad[0]}, {bad[1]}\) outside 0\.\.100"
        with pytest.raises(ValueError, match=said):
            simulate_episode("vertical", *bad)
        with pytest.raises(ValueError, match=said):
            simulate_episodes("vertical", [(20, 20), bad])
    with pytest.raises(ValueError):
        simulate_episode("vertical", 20, 20, duration_s=0.0)
    with pytest.raises(ValueError):
        simulate_episode("vertical", 20, 20, seed=-1)
    assert simulate_episodes("vertical", [], episodes_per_pair=3) == []
