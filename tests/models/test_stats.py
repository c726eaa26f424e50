"""The one statistics module (models/stats.py): t quantile, t-interval, support clipping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from models.stats import column_intervals, interval, t975, t975_of_counts, within_support


def test_t975_is_students_quantile_to_double_precision_then_close():
    for df in range(1, 31):  # the table: what the traces' bands compare at 1e-9 absolute
        assert t975(df) == pytest.approx(sps.t.ppf(0.975, df), rel=1e-15, abs=0), df
    for df in (31, 40, 100, 1000, 10**6):
        assert t975(df) == pytest.approx(sps.t.ppf(0.975, df), rel=2e-8), df
    with pytest.raises(ValueError):
        t975(0)


def test_t975_of_counts_is_nan_below_two():
    got = t975_of_counts(np.array([[0, 1, 2], [3, 2, 40]]))
    assert got.shape == (2, 3)
    assert np.isnan(got[0, :2]).all()
    assert got[0, 2] == t975(1) and got[1, 0] == t975(2) and got[1, 2] == t975(39)


def test_column_intervals_are_the_scalar_interval_per_column():
    rng = np.random.default_rng(3)
    x = rng.normal(10.0, 4.0, size=(7, 5))
    x[rng.random(x.shape) < 0.3] = np.nan
    x[:, 4] = np.nan
    x[0, 4] = 2.0  # one value: a mean, no interval
    lower = np.array([-np.inf, 9.0, -np.inf, 0.0, 0.0])
    upper = np.array([np.inf, np.inf, 11.0, 12.0, np.inf])
    n, mean, lo, hi = column_intervals(x, lower, upper)
    for j in range(5):
        col = [v for v in x[:, j] if not math.isnan(v)]
        support = (
            None if math.isinf(lower[j]) else float(lower[j]),
            None if math.isinf(upper[j]) else float(upper[j]),
        )
        iv = interval(col, support)
        assert n[j] == len(col)
        assert mean[j] == pytest.approx(iv["mean"], rel=1e-13)
        if len(col) < 2:
            assert math.isnan(lo[j]) and math.isnan(hi[j]) and iv["ci_low"] is None
        else:
            assert lo[j] == pytest.approx(iv["ci_low"], rel=1e-12)
            assert hi[j] == pytest.approx(iv["ci_high"], rel=1e-12)
    x2 = np.array([[1.0, 2.0], [3.0, np.nan], [5.0, np.nan]])
    _, m2, lo2, hi2 = column_intervals(x2)
    half = sps.t.ppf(0.975, 2) * np.std([1.0, 3.0, 5.0], ddof=1) / math.sqrt(3)
    assert m2[0] == 3.0 and lo2[0] == pytest.approx(3.0 - half, rel=1e-14)
    assert hi2[0] == pytest.approx(3.0 + half, rel=1e-14)


def test_within_support_keeps_the_mean_inside():
    lo, hi = within_support(np.array([5.0, -1.0]), np.array([10.0, 1.0]), np.zeros(2), np.ones(2))
    assert lo.tolist() == [0.0, -1.0]  # clipped; the support widened to a stray mean
    assert hi.tolist() == [5.0, 0.0]
