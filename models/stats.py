"""The statistics every caller shares: Student's t quantile, the 95% t-interval, support clipping.

Pure numpy (no scipy: the web process imports ``models`` and stays light).  One
definition each, used by the outcome metrics (``models.outcomes``: per-pair
intervals), fitted Q evaluation (``models.fqe``: across replicates), the
closed-loop value (``models.ground_truth``) and the backend's traces
(``backend.analysis.band``).

* ``Z975``: the 97.5% quantile of the standard normal (a Gaussian posterior's 95% interval,
  ``backend.recommendations.assessment``; the limit of ``t975``).
* ``t975(df)``: the 97.5% quantile of Student's t (exact table to 30 degrees of
  freedom, then the Cornish-Fisher expansion, relative error < 2e-8).
* ``t975_of_counts(n)``: elementwise ``t975(n - 1)`` of an array of counts, NaN below 2.
* ``within_support(mean, half, lower, upper)``: the interval ``mean +- half``
  intersected with the values the quantity can take, never moving the mean out.
* ``column_intervals(x, lower, upper)``: per column of ``x`` (rows: observations,
  NaN: none) the count, mean and 95% t-interval for the mean within the support,
  vectorised (the traces' bands, the metrics of many pairs at once).
* ``interval(values, support)``: the same for one list of values as
  ``{"mean", "ci_low", "ci_high"}``, summed with ``math.fsum`` (the mean is the exact
  plain mean).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: The 97.5% quantile of the standard normal distribution.
Z975 = 1.959963984540054

#: A quantity's support: (lowest, highest) value it can take, None on an unbounded side.
Support = tuple[float | None, float | None]

# 97.5% quantiles of Student's t for 1..30 degrees of freedom, to double precision.
_T975 = (
    12.706204736174694,
    4.302652729749462,
    3.1824463052837078,
    2.7764451051977934,
    2.5705818356363146,
    2.4469118511449786,
    2.364624251592784,
    2.306004135204166,
    2.262157162798205,
    2.228138851986274,
    2.200985160091639,
    2.1788128296672284,
    2.1603686564627913,
    2.144786687917804,
    2.131449545559776,
    2.1199052992212546,
    2.1098155778333156,
    2.1009220402410382,
    2.0930240544083087,
    2.085963447265864,
    2.0796138447276795,
    2.0738730679040254,
    2.0686576104190486,
    2.0638985616280245,
    2.0595385527532972,
    2.0555294386428735,
    2.0518305164802846,
    2.0484071417952454,
    2.045229642132703,
    2.0422724563012378,
)


def t975(df: int) -> float:
    """97.5% quantile of Student's t with ``df`` degrees of freedom (exact table to 30,
    then the Cornish-Fisher expansion, relative error < 2e-8)."""
    if df < 1:
        raise ValueError("df must be >= 1")
    if df <= 30:
        return _T975[df - 1]
    z = Z975
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


def t975_of_counts(n: np.ndarray) -> np.ndarray:
    """``t975(n - 1)`` for every count of ``n`` (NaN below 2); counts take few distinct
    values, so each quantile is computed once."""
    values, inverse = np.unique(np.asarray(n).reshape(-1), return_inverse=True)
    table = np.array([t975(int(v) - 1) if v >= 2 else np.nan for v in values.tolist()])
    return table[inverse].reshape(np.shape(n))


def within_support(
    mean: np.ndarray, half: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(ci_low, ci_high)``: the t-interval ``mean +- half`` intersected with the support
    ``[lower, upper]`` (``-inf`` / ``inf`` on an unbounded side), elementwise.

    The mean of values inside the support lies inside it, so the intersection holds the
    mean and keeps the interval's coverage; the support is widened to the mean should the
    values stray outside it (rounding, data from outside the device), so that the mean is
    always inside its interval and never changed.
    """
    low = np.maximum(mean - half, np.minimum(lower, mean))
    high = np.minimum(mean + half, np.maximum(upper, mean))
    return low, high


def support_arrays(supports: Sequence[Support]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds as float arrays, ``-inf`` / ``inf`` for None."""
    lower = np.array([-math.inf if lo is None else lo for lo, _ in supports], dtype=float)
    upper = np.array([math.inf if hi is None else hi for _, hi in supports], dtype=float)
    return lower, upper


def column_intervals(
    x: np.ndarray, lower: np.ndarray | float = -math.inf, upper: np.ndarray | float = math.inf
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(n, mean, ci_low, ci_high)`` per column of ``x`` (observations x quantities, NaN:
    no value): the 95% Student t-interval for the mean, ``mean +- t_{0.975, n-1} * sd /
    sqrt(n)`` (``sd`` with ``n - 1``), within the support ``[lower, upper]`` (per column or
    one for all; see ``within_support``).  ``mean`` is NaN without values, the interval
    NaN below two."""
    ok = ~np.isnan(x)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.where(ok, x, 0.0).sum(axis=0) / np.maximum(n, 1), np.nan)
        dev = np.where(ok, x - mean, 0.0)
        sd = np.sqrt((dev * dev).sum(axis=0) / np.maximum(n - 1, 1))
        half = t975_of_counts(n) * sd / np.sqrt(np.maximum(n, 1))
        low, high = within_support(mean, half, np.asarray(lower), np.asarray(upper))
    return n, mean, low, high


def interval(
    values: Sequence[float | None], support: Support = (None, None)
) -> dict[str, float | None]:
    """``{"mean", "ci_low", "ci_high"}`` over the values that are not None (nor NaN).

    The 95% Student t-interval for the mean, ``mean +- t_{0.975, n-1} * sd / sqrt(n)``
    (``sd`` with ``n - 1``), intersected with ``support`` (``(lower, upper)``, None:
    unbounded), see ``within_support``; ``ci_low`` and ``ci_high`` are None with fewer
    than two values, everything None with none.  The mean is the plain mean (``fsum``)
    whatever the support.
    """
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"mean": None, "ci_low": None, "ci_high": None}
    n = len(vals)
    mean = math.fsum(vals) / n
    if n < 2:
        return {"mean": mean, "ci_low": None, "ci_high": None}
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (n - 1))
    half = t975(n - 1) * sd / math.sqrt(n)
    lower, upper = support_arrays([support])
    low, high = within_support(np.array([mean]), np.array([half]), lower, upper)
    return {"mean": mean, "ci_low": float(low[0]), "ci_high": float(high[0])}


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="mergesort")
    r = np.empty(x.size)
    r[order] = np.arange(x.size, dtype=float)
    xs = x[order]
    # average ranks of ties
    bounds = np.flatnonzero(np.diff(xs) != 0) + 1
    starts = np.concatenate(([0], bounds))
    ends = np.concatenate((bounds, [x.size]))
    for s, e in zip(starts, ends, strict=True):
        if e - s > 1:
            r[order[s:e]] = 0.5 * (s + e - 1)
    return r


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman's rho (average ranks for ties); None if either side is constant or < 3 points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    rx, ry = _ranks(x), _ranks(y)
    rx -= rx.mean()
    ry -= ry.mean()
    return float((rx * ry).sum() / np.sqrt((rx * rx).sum() * (ry * ry).sum()))


def spearman_interval(rho: float, n: int, level: float = 0.95) -> tuple[float, float] | None:
    """The ``level`` interval of Spearman's rho from ``n`` pairs: Fisher's z with Bonett &
    Wright's (2000) standard error ``sqrt((1 + rho**2 / 2) / (n - 3))``; None for n < 4."""
    if n < 4:
        return None
    from statistics import NormalDist

    r = min(max(rho, -0.999999), 0.999999)
    z = math.atanh(r)
    half = NormalDist().inv_cdf(0.5 + level / 2) * math.sqrt((1.0 + r * r / 2.0) / (n - 3))
    return math.tanh(z - half), math.tanh(z + half)
