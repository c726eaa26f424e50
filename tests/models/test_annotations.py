"""The simulator's lab annotations and drifting sensor; the measures built for them."""

from __future__ import annotations

import numpy as np
import pytest

from models import simulator as sim
from models.outcomes import LOW_DRIVE_RANGE, LOW_DRIVE_SHARE, episode_outcomes


def _pair(profile: str = "noisy-sensor", annotate: bool = True, **kw):
    return sim.simulate_episodes(
        "vertical", [(20, 20), (45, 45)], profile=profile, episodes_per_pair=2,
        duration_s=20, seed=3, annotate=annotate, **kw,
    )  # fmt: skip


def test_annotating_leaves_the_data_as_it_was_and_adds_the_lab_channels():
    plain, annotated = _pair(annotate=False), _pair()
    for a, b in zip(plain, annotated, strict=True):
        np.testing.assert_array_equal(a.angle_deg, b.angle_deg)
        np.testing.assert_array_equal(a.biceps_effort, b.biceps_effort)
        assert a.channels == {}
        assert set(b.channels) == {"daq_0", "daq_1", "intention", "fighting"}
        assert all(v.shape == b.time_s.shape for v in b.channels.values())


def test_clean_labels_follow_the_truth_and_the_noise_stays_near_changes_or_drops_out():
    for e in _pair():
        t = e.truth
        drive = t["intended_drive"]
        np.testing.assert_array_equal(
            t["intention"], np.where(drive > 0, 1, np.where(drive < 0, 2, 0))
        )
        step = np.sign(np.diff(e.angle_deg))
        want = np.where(drive > 0, 1, np.where(drive < 0, -1, 0))[:-1]
        expected = (step != 0) & (step != want)
        np.testing.assert_array_equal(t["fighting"][:-1] > 0, expected)
        assert t["fighting"][-1] == 0 and t["fighting_share"] == pytest.approx(t["fighting"].mean())
        for name in ("intention", "fighting"):
            noisy, clean = e.channels[name], t[name]
            differ = np.flatnonzero(np.isfinite(noisy) & (noisy != clean))
            change = np.flatnonzero(np.diff(clean) != 0)
            k = int(round(sim.LABEL_EDGE_S * 20))
            for i in differ:  # a flipped label lies within LABEL_EDGE_S of a change
                assert np.min(np.abs(change - i + 0.5)) <= k
            assert np.isnan(noisy).mean() < 0.1  # dropouts are short


def test_pressure_rises_on_the_side_the_user_pushes_when_the_device_does_not_follow():
    e = _pair()[2]  # (45, 45): high thresholds, the user pushes against a still brace
    force = e.truth["interaction_force_deg_s"]
    pushing_flex = force > sim.DAQ_DEG_S_PER_UNIT
    assert pushing_flex.any()
    d0 = e.channels["daq_0"] - sim.DAQ_OFFSET[0]
    assert d0[pushing_flex].mean() > 0.9 and abs(np.median(d0[~pushing_flex & (force > -1)])) < 0.2


def test_a_drifting_sensor_moves_the_arm_while_the_user_holds_at_low_thresholds():
    def undriven(profile: str) -> float:
        eps = sim.simulate_episodes(
            "vertical", [(20, 20)], profile=profile, episodes_per_pair=4, duration_s=40, seed=1
        )
        return float(np.mean([e.truth["unintended_motion_deg_per_min"] for e in eps]))

    assert undriven("noisy-sensor") > 3 * max(undriven("typical"), 1.0)


def test_populations_draw_drifting_sensors_and_keep_every_other_parameter():
    pop = sim.sample_population(16, 202)
    drifting = [p for p in pop if p.sensor_drift > 0]
    assert 0 < len(drifting) < 16
    lo, hi = sim.SENSOR_DRIFT_RANGE
    assert all(lo <= p.sensor_drift <= hi for p in drifting)
    assert all("drifting sensor" in p.description for p in drifting)
    with pytest.raises(ValueError, match="sensor_drift"):
        sim.PatientProfile(name="x", description="x", sensor_drift=-1.0)


def test_low_drive_motion_counts_steps_whose_driving_effort_is_low_in_its_own_range():
    n = 200
    t = np.arange(n) * 0.05
    eb = np.full(n, 10.0)
    eb[:100] = np.linspace(0, 100, 100)  # the biceps' range in the episode: 0..100
    et = np.zeros(n)
    a = np.zeros(n)
    a[1:] = np.cumsum(np.full(n - 1, 0.5))  # flexion of 0.5 deg at every step
    o = episode_outcomes(t, a, eb, et)
    lo, hi = np.quantile(eb, LOW_DRIVE_RANGE, method="inverted_cdf")
    cut = lo + LOW_DRIVE_SHARE * (hi - lo)
    steps = np.count_nonzero(eb[:-1] < cut)
    assert o.metrics["low_drive_motion"] == pytest.approx(0.5 * steps / (t[-1] / 60))
    assert o.extension["low_drive_motion"] == 0.0


def test_interaction_force_is_the_mean_deviation_of_both_pressures_from_their_medians():
    n = 50
    t = np.arange(n) * 0.05
    d0 = np.full(n, -3.0)
    d0[:10] = -1.0
    d1 = np.full(n, 2.0)
    d1[5] = np.nan  # no reading
    o = episode_outcomes(t, np.zeros(n), np.zeros(n), np.zeros(n), pressure=np.stack([d0, d1]))
    assert o.metrics["interaction_force"] == pytest.approx(10 * 2.0 / n)
    assert (
        episode_outcomes(t, np.zeros(n), np.zeros(n), np.zeros(n)).metrics["interaction_force"]
        is None
    )
    with pytest.raises(ValueError, match="pressure"):
        episode_outcomes(t, np.zeros(n), np.zeros(n), np.zeros(n), pressure=d0)
