"""Tests of the outcome metrics (models/outcomes/) and the simulator's truth additions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

from models import outcomes as oc
from models.outcomes import (
    METRIC_NAMES,
    METRICS,
    OUTCOMES_VERSION,
    episode_outcomes,
    interval,
    metric_registry,
    outcomes_many,
    pair_outcomes,
    segment_movements,
    sparc,
    t975,
)
from models.outcomes import pairs as oc_pairs
from models.simulator import (
    POPULATION_RANGES,
    PatientProfile,
    sample_population,
    simulate_episode,
    simulate_episodes,
    true_score,
)

HZ = 20.0
REST_B, REST_T, DRIVE = 5.0, 4.0, 40.0


class Builder:
    """A hand-built episode: holds and minimum-jerk moves, efforts set per phase."""

    def __init__(self, start_deg: float = 30.0) -> None:
        self.angle: list[float] = [start_deg]
        self.eb: list[float] = [REST_B]
        self.et: list[float] = [REST_T]

    def _extend(self, angles, eb, et) -> None:
        self.angle += list(angles)
        self.eb += list(eb)
        self.et += list(et)

    def hold(self, seconds: float, eb: float = REST_B, et: float = REST_T) -> Builder:
        k = int(round(seconds * HZ))
        self._extend([self.angle[-1]] * k, [eb] * k, [et] * k)
        return self

    def move(
        self, to_deg: float, seconds: float, eb: float | None = None, et: float | None = None
    ) -> Builder:
        """A minimum-jerk move; as on the device, the efforts of sample i move the arm to i + 1."""
        k = int(round(seconds * HZ))
        tau = np.arange(1, k + 1) / k
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        a0 = self.angle[-1]
        flex = to_deg > a0
        eb = eb if eb is not None else (DRIVE if flex else REST_B)
        et = et if et is not None else (REST_T if flex else DRIVE)
        self.eb[-1], self.et[-1] = eb, et
        self._extend(a0 + (to_deg - a0) * s, [eb] * (k - 1) + [REST_B], [et] * (k - 1) + [REST_T])
        return self

    def drive_early(self, seconds: float, muscle: str) -> Builder:
        """Raise the given muscle's effort for the last ``seconds`` of the preceding hold."""
        k = int(round(seconds * HZ))
        arr = self.eb if muscle == "biceps" else self.et
        for i in range(1, k + 1):
            arr[-i] = DRIVE
        return self

    def arrays(self):
        n = len(self.angle)
        t = np.arange(n) / HZ
        return t, np.array(self.angle), np.array(self.eb), np.array(self.et)


def two_moves() -> Builder:
    return Builder(30.0).hold(1.0).move(90.0, 1.5).hold(1.0).move(40.0, 1.5).hold(1.0)


# ------------------------------------------------------------------ segmentation


def test_segmentation_counts_directions_and_excursions():
    t, a, eb, et = two_moves().arrays()
    mv = segment_movements(t, a, eb, et)
    assert list(mv["direction"]) == ["flexion", "extension"]
    assert list(mv["driving_muscle"]) == ["biceps", "triceps"]
    np.testing.assert_allclose(mv["excursion_deg"], [60.0, 50.0], atol=0.5)
    assert not mv["brief"].any() and not mv["reversal"].any()
    # onsets a little after the planned starts (1.0 s and 3.5 s): speed must pass 5 deg/s
    assert 1.0 < mv["start_s"][0] < 1.3 and 3.5 < mv["start_s"][1] < 3.8
    assert 2.2 < mv["end_s"][0] < 2.5 and 4.7 < mv["end_s"][1] < 5.0
    # minimum-jerk peak speed: 1.875 * amplitude / duration
    np.testing.assert_allclose(mv["peak_speed_deg_s"], [75.0, 62.5], rtol=0.03)
    np.testing.assert_array_equal(mv["speed_peaks"], [1.0, 1.0])


def test_short_pauses_merge_long_pauses_split_and_short_runs_are_not_movements():
    # two flexions back to back (the speed dips below onset for 0.1 s: merged), then a
    # third after a 1 s hold (split)
    b = Builder(10.0).hold(0.5).move(50.0, 0.8).move(90.0, 0.8).hold(1.0)
    b.move(120.0, 1.0).hold(0.5)
    t, a, eb, et = b.arrays()
    v = np.abs(np.gradient(a, t))
    assert np.any(v[15:40] <= oc.ONSET_SPEED_DEG_S)  # the speed dips below onset inside
    mv = segment_movements(t, a, eb, et)
    assert list(mv["direction"]) == ["flexion", "flexion"]
    np.testing.assert_allclose(mv["excursion_deg"], [80.0, 30.0], atol=0.5)
    # a 0.15 s twitch (3 samples above onset speed) is no movement
    b = Builder(50.0).hold(1.0)
    b.angle += [51.0, 52.0, 53.0]
    b.eb += [REST_B] * 3
    b.et += [REST_T] * 3
    b.hold(1.0)
    t, a, eb, et = b.arrays()
    assert len(segment_movements(t, a, eb, et)["start_s"]) == 0


def test_batch_equals_one_by_one():
    eps = [two_moves().arrays(), Builder(80.0).hold(0.5).move(20.0, 2.0).hold(0.5).arrays()]
    sims = simulate_episodes("vertical", [(20, 30), (45, 25)], episodes_per_pair=1, seed=3)
    eps += [(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort) for e in sims]
    starts = np.cumsum([0] + [len(e[0]) for e in eps[:-1]])
    batch = outcomes_many(*(np.concatenate([e[i] for e in eps]) for i in range(4)), starts)
    for one, e in zip(batch, eps, strict=True):
        alone = episode_outcomes(*e)
        assert one.metrics == alone.metrics
        assert one.flexion == alone.flexion and one.extension == alone.extension
        for c in oc.MOVEMENT_COLUMNS:
            np.testing.assert_array_equal(one.movements[c], alone.movements[c])


def test_batch_equals_one_by_one_when_a_movement_runs_to_an_episodes_end():
    """A speed peak is never counted at an episode's last sample because the next
    episode's first sample happens to be slower (found storing simulated uploads)."""
    sims = simulate_episodes(
        "vertical", [(20.0, 20.0), (20.0, 40.0)], episodes_per_pair=2, duration_s=8.0, seed=5
    )
    eps = [(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort) for e in sims]
    starts = np.cumsum([0] + [len(e[0]) for e in eps[:-1]])
    batch = outcomes_many(*(np.concatenate([e[i] for e in eps]) for i in range(4)), starts)
    for one, e in zip(batch, eps, strict=True):
        alone = episode_outcomes(*e)
        assert one.metrics == alone.metrics
        np.testing.assert_array_equal(one.movements["speed_peaks"], alone.movements["speed_peaks"])


# ------------------------------------------------------------------ metrics with known answers


def test_metrics_on_a_known_episode():
    t, a, eb, et = two_moves().arrays()
    o = episode_outcomes(t, a, eb, et)
    m = o.metrics
    minutes = (t[-1] - t[0]) / 60.0
    assert m["rom_deg"] == pytest.approx(55.0, abs=0.5)
    assert o.flexion["rom_deg"] == pytest.approx(60.0, abs=0.5)
    assert o.extension["rom_deg"] == pytest.approx(50.0, abs=0.5)
    assert m["range_deg"] == pytest.approx(60.0)
    assert m["movements_per_min"] == pytest.approx(2 / minutes)
    assert o.flexion["movements_per_min"] == pytest.approx(1 / minutes)
    assert m["excursion_per_min"] == pytest.approx(110.0 / minutes, rel=0.01)
    assert o.extension["excursion_per_min"] == pytest.approx(50.0 / minutes, rel=0.01)
    assert m["effort_to_move"] == pytest.approx(DRIVE)  # the driving muscle only
    assert m["cocontraction"] == pytest.approx((REST_T * 1 + REST_B * 1) / 2, abs=0.6)
    assert o.flexion["cocontraction"] == pytest.approx(REST_T)
    assert o.extension["cocontraction"] == pytest.approx(REST_B)
    assert m["speed_peaks"] == 1.0
    assert m["effort_without_motion"] == 0.0
    assert m["unintended_motion"] == 0.0
    assert m["fighting_share"] is None
    # SPARC per movement is the single-profile function on that movement's speeds
    mv = o.movements
    v = np.gradient(a, t)
    i0 = int(round(mv["start_s"][0] * HZ))
    i1 = int(round(mv["end_s"][0] * HZ))
    expect = sparc(np.abs(v[i0 : i1 + 1]), HZ, padlevel=oc.SPARC_PADLEVEL)
    assert mv["sparc"][0] == pytest.approx(expect, rel=1e-4)
    assert -2.5 < m["sparc"] < -1.2  # a smooth minimum-jerk movement


def test_onset_latency_from_effort_rise_to_movement_onset():
    b = Builder(30.0).hold(1.0).drive_early(0.5, "biceps").move(90.0, 1.5).hold(1.0)
    t, a, eb, et = b.arrays()
    o = episode_outcomes(t, a, eb, et)
    onset = o.movements["start_s"][0]
    # the effort rose at 0.5 s, the arm passed the onset speed a little after 1.0 s
    assert o.metrics["onset_latency_s"] == pytest.approx(onset - 0.5, abs=0.051)
    assert 0.5 < o.metrics["onset_latency_s"] < 0.8
    assert o.extension["onset_latency_s"] is None


def test_effort_without_motion_and_unreachable_triceps_threshold():
    # the arm flexes, then the triceps pushes for 2 s but nothing moves (threshold out of reach)
    b = Builder(30.0).hold(1.0).move(90.0, 1.5).hold(0.5).hold(2.0, et=DRIVE).hold(1.0)
    t, a, eb, et = b.arrays()
    o = episode_outcomes(t, a, eb, et)
    assert o.flexion["movements_per_min"] > 0
    assert o.extension["movements_per_min"] == 0.0
    assert o.flexion["rom_deg"] == pytest.approx(60.0, abs=0.5)
    assert o.extension["rom_deg"] is None and o.extension["effort_to_move"] is None
    n = len(t)
    assert o.extension["effort_without_motion"] == pytest.approx(40 / n)
    # the flexion's slow first and last samples (biceps up, speed below onset) are
    # within PUSH_MARGIN_S of the movement: not effort without motion
    assert o.flexion["effort_without_motion"] == 0.0
    assert o.metrics["effort_without_motion"] == pytest.approx(40 / n)


def test_unintended_motion_counts_motion_at_rest_only():
    # a driven flexion, then a 10 deg extension drift with both efforts at rest
    b = Builder(30.0).hold(1.0).move(90.0, 1.5).hold(1.0)
    b.move(80.0, 1.5, eb=REST_B, et=REST_T).hold(1.0)
    t, a, eb, et = b.arrays()
    o = episode_outcomes(t, a, eb, et)
    minutes = (t[-1] - t[0]) / 60.0
    assert o.metrics["unintended_motion"] == pytest.approx(10.0 / minutes, rel=1e-6)
    assert o.extension["unintended_motion"] == pytest.approx(10.0 / minutes, rel=1e-6)
    assert o.flexion["unintended_motion"] == 0.0


def test_fighting_share():
    t, a, eb, et = two_moves().arrays()
    f = np.zeros(t.size, dtype=bool)
    f[: t.size // 4] = True
    o = episode_outcomes(t, a, eb, et, fighting=f)
    assert o.metrics["fighting_share"] == pytest.approx((t.size // 4) / t.size)
    assert "fighting_share" not in o.flexion
    o01 = episode_outcomes(t, a, eb, et, fighting=f.astype(int))
    assert o01.metrics["fighting_share"] == o.metrics["fighting_share"]


# ------------------------------------------------------------------ degenerate and bad input


def test_constant_angle_gives_none_for_movement_metrics():
    t = np.arange(200) / HZ
    o = episode_outcomes(t, np.full(200, 45.0), np.full(200, 8.0), np.full(200, 6.0))
    for name in ("rom_deg", "movements_per_min", "sparc", "speed_peaks", "effort_to_move"):
        assert o.metrics[name] is None, name
        assert o.flexion[name] is None and o.extension[name] is None
    assert o.metrics["onset_latency_s"] is None and o.metrics["cocontraction"] is None
    assert o.metrics["range_deg"] == 0.0 and o.metrics["unintended_motion"] == 0.0
    assert o.movement_count == 0 and o.movement_records() == []
    for v in list(o.metrics.values()) + list(o.flexion.values()):
        assert v is None or math.isfinite(v)


def test_one_sample_gives_none_everywhere():
    o = episode_outcomes([0.0], [30.0], [5.0], [3.0])
    assert set(o.metrics) == set(METRIC_NAMES)
    assert all(v is None for v in o.metrics.values())
    assert all(v is None for v in o.flexion.values())
    agg = pair_outcomes([o])
    assert agg["rom_deg"] == {
        "mean": None,
        "ci_low": None,
        "ci_high": None,
        "flexion": {"mean": None, "ci_low": None, "ci_high": None},
        "extension": {"mean": None, "ci_low": None, "ci_high": None},
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda x: x[1].__setitem__(5, np.nan), "angle_deg is not finite at sample 5"),
        (lambda x: x[2].__setitem__(0, np.inf), "biceps_effort is not finite"),
        (lambda x: x.__setitem__(3, x[3][:-1]), "triceps_effort has"),
        (lambda x: x[0].__setitem__(7, x[0][6]), "time_s must increase strictly"),
    ],
)
def test_bad_input_names_the_problem(change, message):
    arrays = [np.array(v, dtype=float) for v in two_moves().arrays()]
    change(arrays)
    with pytest.raises(ValueError, match=message):
        episode_outcomes(*arrays)


def test_bad_starts_and_empty_input():
    t, a, eb, et = two_moves().arrays()
    with pytest.raises(ValueError, match="starts"):
        outcomes_many(t, a, eb, et, [1, 10])
    with pytest.raises(ValueError, match="empty"):
        episode_outcomes([], [], [], [])
    assert outcomes_many([], [], [], [], []) == []
    # time may go back between episodes, not inside one
    two = [np.concatenate([x, x]) for x in (t, a, eb, et)]
    assert len(outcomes_many(*two, [0, t.size])) == 2


# ------------------------------------------------------------------ registry and per pair


def test_registry_shape():
    reg = metric_registry()
    assert [r["name"] for r in reg] == list(METRIC_NAMES)
    assert len(set(METRIC_NAMES)) == len(METRIC_NAMES)
    for r, m in zip(reg, METRICS, strict=True):
        assert set(r) == {"name", "unit", "direction", "definition", "reference", "support"}
        assert r["direction"] in ("higher", "lower")
        assert r["definition"] and r["reference"] and r["unit"]
        assert r["support"] == {"lower": m.support[0], "upper": m.support[1]}
        lo, hi = m.support
        assert lo is None or hi is None or lo < hi, m.name
    need = {
        "rom_deg",
        "movements_per_min",
        "sparc",
        "speed_peaks",
        "effort_to_move",
        "onset_latency_s",
        "effort_without_motion",
        "cocontraction",
        "unintended_motion",
        "fighting_share",
    }
    assert need <= set(METRIC_NAMES)
    assert isinstance(OUTCOMES_VERSION, int)


def test_t_quantiles_match_scipy():
    for df in list(range(1, 40)) + [50, 100, 1000]:
        assert t975(df) == pytest.approx(stats.t.ppf(0.975, df), abs=2e-5), df


def test_interval_is_a_t_interval():
    r = interval([1.0, 2.0, 3.0, None])
    assert r["mean"] == pytest.approx(2.0)
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert r["ci_low"] == pytest.approx(2.0 - half) and r["ci_high"] == pytest.approx(2.0 + half)
    assert interval([4.0]) == {"mean": 4.0, "ci_low": None, "ci_high": None}
    assert interval([]) == {"mean": None, "ci_low": None, "ci_high": None}


SUPPORT = {m.name: m.support for m in METRICS}


def _stored(metrics: dict[str, float], per_direction: dict[str, float] | None = None) -> dict:
    """An episode's outcomes in the stored form, only the given metrics known."""
    d = per_direction or {}
    return {"metrics": dict(metrics), "flexion": dict(d), "extension": dict(d)}


def test_supports_follow_the_definitions():
    assert SUPPORT["rom_deg"] == (oc.BRIEF_DEG, oc.MAX_SPAN_DEG)  # completed movements only
    assert SUPPORT["range_deg"] == (0.0, oc.MAX_SPAN_DEG)
    for name in ("excursion_per_min", "path_per_min", "movements_per_min", "unintended_motion"):
        assert SUPPORT[name] == (0.0, None), name
    assert SUPPORT["onset_latency_s"] == (0.0, None)  # the code clips latency at 0
    assert SUPPORT["effort_mean"] == (0.0, 200.0)  # biceps + triceps
    assert SUPPORT["effort_to_move"] == SUPPORT["cocontraction"] == (0.0, 100.0)
    assert SUPPORT["effort_without_motion"] == SUPPORT["fighting_share"] == (0.0, 1.0)
    assert SUPPORT["sparc"] == (None, 0.0)
    assert SUPPORT["speed_peaks"] == (1.0, None)


def test_max_span_is_the_angle_range_uploads_accept():
    from backend.ingest.segment import ANGLE_RANGE, ANGLE_SLACK, EFFORT_RANGE

    assert (ANGLE_RANGE[1] + ANGLE_SLACK) - (ANGLE_RANGE[0] - ANGLE_SLACK) == oc.MAX_SPAN_DEG
    assert (0.0, oc.MAX_EFFORT) == EFFORT_RANGE


def test_simulated_metrics_lie_in_their_supports():
    eps = simulate_episodes(
        "vertical", [(15, 15), (30, 45), (60, 60)], episodes_per_pair=3, seed=9, duration_s=20
    )
    outs = [episode_outcomes(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort) for e in eps]
    seen = 0
    for o in outs:
        for part in (o.metrics, o.flexion, o.extension):
            for name, v in part.items():
                if v is None:
                    continue
                lo, hi = SUPPORT[name]
                assert (lo is None or v >= lo) and (hi is None or v <= hi), (name, v)
                seen += 1
    assert seen > 200


def test_two_spread_episodes_of_a_non_negative_metric_keep_ci_low_non_negative():
    eps = [_stored({"range_deg": 4.0, "path_per_min": 3.0}, {"rom_deg": 6.0})]
    eps.append(_stored({"range_deg": 120.0, "path_per_min": 900.0}, {"rom_deg": 110.0}))
    agg = pair_outcomes(eps)
    for name, values, d in (
        ("range_deg", [4.0, 120.0], None),
        ("path_per_min", [3.0, 900.0], None),
        ("rom_deg", [6.0, 110.0], "flexion"),
    ):
        iv = agg[name] if d is None else agg[name][d]
        plain = interval(values)  # the bare t-interval, t = 12.7: below zero
        assert plain["ci_low"] < 0, name
        lo, hi = SUPPORT[name]
        assert iv["ci_low"] == max(plain["ci_low"], lo) >= 0, name
        assert iv["ci_high"] == (plain["ci_high"] if hi is None else min(plain["ci_high"], hi))
        assert iv["mean"] == pytest.approx(np.mean(values), rel=1e-12), name
    assert agg["range_deg"]["ci_high"] == oc.MAX_SPAN_DEG
    assert agg["path_per_min"]["ci_high"] > 900.0  # unbounded above: untouched


def test_a_share_stays_within_zero_and_one():
    agg = pair_outcomes(
        [
            _stored(
                {"effort_without_motion": 0.02, "fighting_share": 0.9},
                {"effort_without_motion": 0.0},
            ),
            _stored(
                {"effort_without_motion": 0.95, "fighting_share": 0.05},
                {"effort_without_motion": 0.7},
            ),
        ]
    )
    for iv in (
        agg["effort_without_motion"],
        agg["fighting_share"],
        agg["effort_without_motion"]["extension"],
    ):
        assert iv["ci_low"] == 0.0 and iv["ci_high"] == 1.0, iv
    assert agg["effort_without_motion"]["mean"] == pytest.approx(0.485)
    assert agg["fighting_share"]["mean"] == pytest.approx(0.475)
    assert interval([0.02, 0.95])["ci_high"] > 1.0  # what the bare t-interval says


def test_a_side_without_a_bound_is_unchanged():
    # SPARC is bounded above by 0, not below: the low end is the t-interval's
    values = [-1.6, -9.0]
    iv = pair_outcomes([_stored({}, {"sparc": v}) for v in values])["sparc"]["flexion"]
    plain = interval(values)
    assert iv["ci_low"] == plain["ci_low"] < -30.0
    assert iv["ci_high"] == 0.0 < plain["ci_high"]
    assert iv["mean"] == plain["mean"]
    # an interval inside the support, and one without any support (scores), are the t-interval
    close = [40.0, 42.0, 41.0]
    inside = pair_outcomes([_stored({"range_deg": v}) for v in close])["range_deg"]
    assert inside == pytest.approx(interval(close))
    assert interval([-3.0, 5.0]) == interval([-3.0, 5.0], (None, None))
    assert interval([-3.0, 5.0])["ci_low"] < -40.0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    values=st.lists(
        st.floats(min_value=-200.0, max_value=400.0, allow_nan=False), min_size=1, max_size=6
    ),
    support=st.tuples(
        st.one_of(st.none(), st.sampled_from([0.0, 1.0, 5.0])),
        st.one_of(st.none(), st.sampled_from([1.0, 135.0, 145.0, 200.0])),
    ).filter(lambda s: s[0] is None or s[1] is None or s[0] < s[1]),
)
def test_the_mean_is_never_changed_and_stays_inside(values, support):
    plain = interval(values)
    iv = interval(values, support)
    x = np.array(values, dtype=float)[:, None]
    (vec,) = oc_pairs._intervals(x, [support])
    assert iv["mean"] == plain["mean"]
    assert vec["mean"] == pytest.approx(plain["mean"], rel=1e-9, abs=1e-9)
    if len(values) < 2:
        assert iv["ci_low"] is iv["ci_high"] is vec["ci_low"] is None
        return
    lo, hi = support
    m = iv["mean"]
    # inside the bare t-interval, holding the mean
    assert plain["ci_low"] <= iv["ci_low"] <= m <= iv["ci_high"] <= plain["ci_high"]
    # inside the support whenever the mean is (it is when the values are)
    if lo is not None and m >= lo:
        assert iv["ci_low"] >= lo
    if hi is not None and m <= hi:
        assert iv["ci_high"] <= hi
    assert vec["ci_low"] == pytest.approx(iv["ci_low"], rel=1e-9, abs=1e-9)
    assert vec["ci_high"] == pytest.approx(iv["ci_high"], rel=1e-9, abs=1e-9)


def test_pair_outcomes_per_direction_and_stored_form():
    eps = simulate_episodes("vertical", [(25, 25)], episodes_per_pair=3, seed=4, duration_s=20)
    outs = [episode_outcomes(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort) for e in eps]
    agg = pair_outcomes(outs)
    assert set(agg) == set(METRIC_NAMES)
    for m in METRICS:
        assert ("flexion" in agg[m.name]) == m.per_direction
    vals = [o.metrics["effort_to_move"] for o in outs]
    assert agg["effort_to_move"]["mean"] == pytest.approx(np.mean(vals))
    assert agg["effort_to_move"]["ci_low"] < agg["effort_to_move"]["mean"]
    flex = [o.flexion["rom_deg"] for o in outs]
    assert agg["rom_deg"]["flexion"]["mean"] == pytest.approx(np.mean(flex))
    # the stored (as_dict) form aggregates the same
    assert pair_outcomes([o.as_dict() for o in outs]) == agg
    # the vectorised intervals are ``interval``'s, for every metric and direction
    for m in METRICS:
        want = {None: interval([o.metrics[m.name] for o in outs], m.support)}
        if m.per_direction:
            want |= {
                d: interval([getattr(o, d)[m.name] for o in outs], m.support) for d in oc.DIRECTIONS
            }
        for d, iv in want.items():
            got = agg[m.name] if d is None else agg[m.name][d]
            for k, v in iv.items():
                assert (got[k] is None) == (v is None) and (
                    v is None or got[k] == pytest.approx(v, rel=1e-12)
                ), (m.name, d, k)
    d = outs[0].as_dict()
    assert d["outcomes_version"] == OUTCOMES_VERSION
    assert len(d["movements"]) == outs[0].movement_count > 0
    assert set(d["movements"][0]) == set(oc.MOVEMENT_COLUMNS)


# ------------------------------------------------------------------ simulator additions


def test_sample_population_is_deterministic_and_wide():
    a = sample_population(12, seed=7)
    b = sample_population(12, seed=7)
    c = sample_population(12, seed=8)
    assert a == b
    assert a != c
    assert sample_population(5, seed=7) == a[:5]  # profile i depends on (seed, i) only
    assert len({p.name for p in a}) == 12
    assert all(isinstance(p, PatientProfile) for p in a)
    for name, (lo, hi, _) in POPULATION_RANGES.items():
        if name.endswith("_logged_max"):
            continue
        vals = [getattr(p, name) for p in sample_population(40, seed=1)]
        assert lo <= min(vals) and max(vals) <= hi, name
        assert max(vals) - min(vals) > 0.5 * (hi - lo), name  # the range is used
    for p in a:
        assert p.biceps_gain * p.max_effort_biceps == pytest.approx(
            np.clip(p.biceps_gain * p.max_effort_biceps, 40.0, 100.0)
        )
    with pytest.raises(ValueError, match="n must be"):
        sample_population(-1, 0)


def test_truth_additions_and_true_score():
    e = simulate_episode("vertical", 35, 30, seed=2, duration_s=20)
    tr = e.truth
    assert tr["tracking_mae_deg"] == pytest.approx(
        np.mean(np.abs(e.angle_deg - tr["target_angle_deg"]))
    )
    assert tr["effort_sum_mean"] == pytest.approx(np.mean(e.biceps_effort + e.triceps_effort))
    minutes = (e.time_s[-1] - e.time_s[0]) / 60.0
    assert tr["duration_min"] == pytest.approx(minutes)
    assert tr["unintended_motion_deg_per_min"] == pytest.approx(
        tr["unintended_motion_deg"] / minutes
    )
    assert tr["voluntary_effort_mean"] == pytest.approx(
        tr["voluntary_biceps_mean"] + tr["voluntary_triceps_mean"]
    )
    assert tr["voluntary_effort_moving_mean"] >= 0 and tr["voluntary_effort_still_mean"] >= 0
    expect = (
        1
        - tr["tracking_mae_deg"] / 20
        - tr["effort_sum_mean"] / 100
        - tr["unintended_motion_deg_per_min"] / 86
    )
    assert true_score(e) == pytest.approx(expect)
    assert true_score(tr) == true_score(e)
    assert true_score(
        {"tracking_mae_deg": 10, "effort_sum_mean": 30, "unintended_motion_deg_per_min": 43}
    ) == pytest.approx(1 - 0.5 - 0.3 - 0.5)


def test_true_score_with_a_part_left_out():
    t = {"tracking_mae_deg": 10, "effort_sum_mean": 30, "unintended_motion_deg_per_min": 43}
    assert true_score(t, without=()) == true_score(t)
    assert true_score(t, without=["tracking"]) == pytest.approx(1 - 0.3 - 0.5)
    assert true_score(t, without=["unintended"]) == pytest.approx(1 - 0.5 - 0.3)
    assert true_score(t, without=["tracking", "effort", "unintended"]) == 1.0
    with pytest.raises(ValueError, match="unknown part"):
        true_score(t, without=["tracking_mae_deg"])


def test_voluntary_effort_rises_with_the_thresholds():
    low = simulate_episodes("vertical", [(20, 20)], episodes_per_pair=3, seed=5, duration_s=20)
    high = simulate_episodes("vertical", [(50, 50)], episodes_per_pair=3, seed=5, duration_s=20)
    v_low = np.mean([e.truth["voluntary_effort_mean"] for e in low])
    v_high = np.mean([e.truth["voluntary_effort_mean"] for e in high])
    assert v_high > v_low > 0


# ------------------------------------------------------------------ validation (slow)

#: Measured with this exact call (bench/validate_outcomes.py --profiles 16 --seed 2
#: --episodes 3, docs/benchmarks.md): unintended_motion 0.57, effort_to_move 0.68.
MEASURED = {
    "unintended_motion|unintended_motion_deg_per_min": 0.57,
    "effort_to_move|voluntary_effort_moving_mean": 0.68,
    "low_drive_motion|unintended_motion_deg_per_min": 0.65,
}


@pytest.mark.slow
def test_validation_correlations_hold():
    from bench.validate_outcomes import validate

    table = validate(profiles=16, seed=2, episodes=3, duration_s=40.0)
    for key, level in MEASURED.items():
        assert table[key]["mean"] >= level - 0.1, (key, table[key])
