"""Traces and summaries against hand computations with numpy and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from backend.analysis import SIGNAL_SUPPORT, band, downsample, episode_metrics, summary, traces
from models.episode import Episode
from models.rewards import paper_reward


def _ep(i, n, th=(20.0, 25.0), rng=None, gains=(None, None)):
    rng = rng or np.random.default_rng(i)
    return Episode(
        id=i,
        task="vertical",
        biceps_threshold=th[0],
        triceps_threshold=th[1],
        biceps_gain=gains[0],
        triceps_gain=gains[1],
        time_s=np.arange(n) * 0.05,
        angle_deg=rng.uniform(0, 135, n),
        biceps_effort=rng.integers(0, 101, n).astype(float),
        triceps_effort=rng.integers(0, 101, n).astype(float),
    )


def test_band_is_the_t_interval_and_null_below_two_episodes():
    eps = [_ep(0, 30), _ep(1, 40), _ep(2, 50)]
    [pair] = traces(eps, "step", decimals=12)
    assert pair["episodes"] == 3 and len(pair["step"]) == 50
    for name, field in (
        ("angle", "angle_deg"),
        ("biceps", "biceps_effort"),
        ("triceps", "triceps_effort"),
    ):
        got = pair[name]
        for step in (0, 29, 35, 45):
            vals = np.array([getattr(e, field)[step] for e in eps if len(getattr(e, field)) > step])
            assert got["n"][step] == len(vals)
            assert got["mean"][step] == pytest.approx(vals.mean(), abs=1e-9)
            if len(vals) >= 2:
                lo, hi = stats.t.interval(
                    0.95, len(vals) - 1, loc=vals.mean(), scale=stats.sem(vals)
                )
                low, high = SIGNAL_SUPPORT[name]  # the t-interval within the signal's range
                assert got["lo"][step] == pytest.approx(max(lo, low), abs=1e-9)
                assert got["hi"][step] == pytest.approx(min(hi, high), abs=1e-9)
            else:
                assert np.isnan(got["lo"][step]) and np.isnan(got["hi"][step])


def test_two_episodes_far_apart_give_a_band_inside_the_devices_range():
    # t = 12.7 with two episodes: the bare interval of angles 2 and 130 is about -750..880 deg
    a, b = _ep(0, 20), _ep(1, 20)
    a.angle_deg[:] = 2.0
    b.angle_deg[:] = 130.0
    a.biceps_effort[:] = 0.0
    b.biceps_effort[:] = 90.0
    [pair] = traces([a, b], "step", decimals=12)
    assert np.all(pair["angle"]["lo"] == -5.0) and np.all(pair["angle"]["hi"] == 140.0)
    assert np.all(pair["biceps"]["lo"] == 0.0) and np.all(pair["biceps"]["hi"] == 100.0)
    assert np.all(pair["angle"]["mean"] == 66.0) and np.all(pair["biceps"]["mean"] == 45.0)
    # close episodes keep their own, narrower interval
    b.angle_deg[:] = 4.0
    [pair] = traces([a, b], "step", decimals=12)
    half = stats.t.ppf(0.975, 1) * 1.0  # sd sqrt(2), sem 1
    assert pair["angle"]["lo"][0] == pytest.approx(max(3.0 - half, -5.0))
    assert pair["angle"]["hi"][0] == pytest.approx(3.0 + half)


def test_normalized_alignment_has_101_points_per_episode_duration():
    eps = [_ep(0, 30), _ep(1, 60)]
    [pair] = traces(eps, "normalized")
    assert len(pair["step"]) == 101 and pair["step"][0] == 0 and pair["step"][-1] == 100
    assert list(pair["angle"]["n"]) == [2] * 101
    assert pair["angle"]["mean"][0] == pytest.approx(
        (eps[0].angle_deg[0] + eps[1].angle_deg[0]) / 2, abs=1e-3
    )
    assert pair["angle"]["mean"][-1] == pytest.approx(
        (eps[0].angle_deg[-1] + eps[1].angle_deg[-1]) / 2, abs=1e-3
    )


def test_pairs_and_gains_are_never_pooled():
    eps = [_ep(0, 20), _ep(1, 20), _ep(2, 20, th=(30, 30)), _ep(3, 20, gains=(2.0, 2.0))]
    out = traces(eps)
    keys = [
        (p["biceps_threshold"], p["triceps_threshold"], p["biceps_gain"], p["episodes"])
        for p in out
    ]
    assert keys == [(20, 25, None, 2), (20, 25, 2.0, 1), (30, 30, None, 1)]


@pytest.mark.parametrize("align", ["step", "normalized"])
@pytest.mark.parametrize("points", [7, 13, 49])
def test_downsampled_traces_are_bins_of_the_full_ones(align, points):
    """Each bin: the mean of the full trace's means over its steps, the envelope of their
    95% intervals (none if a step has none), the fewest episodes; every step in one bin."""
    eps = [_ep(0, 30), _ep(1, 40), _ep(2, 50), _ep(3, 50), _ep(4, 60)]  # 50-59: one episode
    [full] = traces(eps, align, decimals=12)
    [small] = traces(eps, align, decimals=12, points=points)
    steps = np.asarray(full["step"], dtype=float)
    assert small["steps"] == full["steps"] == len(steps)
    assert len(small["step"]) == points
    # the bins partition the steps in order: recover them from the bin middles
    edges = [0]
    for middle in small["step"]:
        lo = edges[-1]
        hi = next(j for j in range(lo + 1, len(steps) + 1) if steps[lo:j].mean() >= middle - 1e-9)
        assert steps[lo:hi].mean() == pytest.approx(middle, abs=1e-9)
        edges.append(hi)
    assert edges[-1] == len(steps)
    sizes = np.diff(edges)
    assert sizes.max() - sizes.min() <= 1
    for name in ("angle", "biceps", "triceps"):
        f, b = full[name], small[name]
        for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            assert b["mean"][i] == pytest.approx(np.nanmean(f["mean"][lo:hi]), abs=1e-9)
            assert b["n"][i] == min(f["n"][lo:hi])
            if np.isnan(f["lo"][lo:hi]).any():
                assert np.isnan(b["lo"][i]) and np.isnan(b["hi"][i])
            else:
                assert b["lo"][i] == pytest.approx(min(f["lo"][lo:hi]), abs=1e-9)
                assert b["hi"][i] == pytest.approx(max(f["hi"][lo:hi]), abs=1e-9)
                assert b["lo"][i] <= b["mean"][i] <= b["hi"][i]
        if align == "step":
            assert np.isnan(b["lo"][-1]), "the last bin has a step with one episode"


def test_downsampling_to_as_many_points_as_steps_changes_nothing():
    eps = [_ep(0, 30), _ep(1, 40)]
    [full] = traces(eps, "step")
    for points in (40, 1000):
        [same] = traces(eps, "step", points=points)
        assert list(same["step"]) == list(full["step"]) and same["steps"] == 40
        for name in ("angle", "biceps", "triceps"):
            for k in ("mean", "lo", "hi", "n"):
                np.testing.assert_array_equal(same[name][k], full[name][k])


def test_downsample_of_a_step_without_episodes_keeps_the_others_mean():
    step = np.arange(4)
    b = band(np.array([[1.0, 3.0, np.nan, 5.0], [3.0, 5.0, np.nan, np.nan]]))
    x, out = downsample(step, {"angle": b}, 2)
    assert list(x) == [0.5, 2.5]
    assert list(out["angle"]["mean"]) == [3.0, 5.0]  # (2 + 4) / 2; step 2 has no mean
    assert list(out["angle"]["n"]) == [2, 0]
    assert np.isnan(out["angle"]["lo"][1])


def test_band_single_row_has_mean_but_no_interval():
    b = band(np.array([[1.0, 2.0, np.nan]]))
    assert list(b["n"]) == [1, 1, 0]
    assert b["mean"][0] == 1 and np.isnan(b["mean"][2])
    assert np.all(np.isnan(b["lo"]))


def test_summary_uses_the_shared_reward_and_averages_episodes():
    eps = [_ep(0, 200), _ep(1, 100)]
    [row] = summary(eps, c=10.0)
    expected = np.mean(
        [np.mean(paper_reward(e.biceps_effort, e.triceps_effort, 20.0, 25.0, c=10.0)) for e in eps]
    )
    assert row["paper_reward_mean"] == pytest.approx(expected)
    assert row["biceps_mean"] == pytest.approx(np.mean([e.biceps_effort.mean() for e in eps]))
    assert row["range_of_motion_deg"] == pytest.approx(np.mean([np.ptp(e.angle_deg) for e in eps]))
    assert 0 <= row["moving_share"] <= 1


def test_moving_share_counts_samples_faster_than_the_jitter_limit():
    t = np.arange(101) * 0.05
    angle = np.concatenate([np.full(50, 30.0), 30 + np.arange(51) * 1.0])  # still, then 20 deg/s
    e = Episode("v", 20, 20, t, angle, np.zeros(101), np.zeros(101), id=1)
    assert episode_metrics(e)["moving_share"] == pytest.approx(50 / 100)


def test_summary_range_and_smoothness_are_the_outcome_metrics():
    """One definition: the summary's range and SPARC are models.outcomes' range_deg and sparc,
    and given stored outcomes, it reads them instead of computing."""
    from models.outcomes import episode_outcomes

    eps = [_ep(0, 200), _ep(1, 100)]
    mets = [
        episode_outcomes(e.time_s, e.angle_deg, e.biceps_effort, e.triceps_effort).metrics
        for e in eps
    ]
    [row] = summary(eps)
    sparcs = [m["sparc"] for m in mets if m["sparc"] is not None]
    assert row["smoothness_sparc"] == (pytest.approx(np.mean(sparcs)) if sparcs else None)
    assert row["range_of_motion_deg"] == pytest.approx(np.mean([m["range_deg"] for m in mets]))
    stored = {e.id: {"range_deg": 11.0 + i, "sparc": -2.0 - i} for i, e in enumerate(eps)}
    [row] = summary(eps, outcomes=stored)
    assert row["range_of_motion_deg"] == pytest.approx(11.5)
    assert row["smoothness_sparc"] == pytest.approx(-2.5)
