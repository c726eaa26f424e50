"""Comparisons on the pair surface: the probit preference by EP, "about the same", and the
BoTorch model the proposals run on (models/comparisons.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from models.comparisons import PREFERENCE_SD, Comparisons
from models.surrogate import Bounds, assess, fit_surrogate

BOUNDS = Bounds.parse({"biceps": [10, 60], "triceps": [10, 60]})
A, B = (20.0, 20.0), (40.0, 40.0)


def _data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pairs = np.array([(b, t) for b in (20, 30, 40) for t in (20, 30, 40)] * 2, dtype=float)
    truth = -((pairs[:, 0] - 30) ** 2 + (pairs[:, 1] - 35) ** 2) / 200
    return pairs, truth + rng.normal(0, 0.3, len(pairs))


def _difference(s, a=A, b=B) -> tuple[float, float]:
    """Posterior mean and sd of f(a) - f(b) (score units), from the joint posterior."""
    x = torch.as_tensor(s.bounds.normalise(np.array([a, b])), dtype=torch.float64)
    mean, cov = s._joint(np.array([a, b]))
    del x
    w = torch.tensor([1.0, -1.0], dtype=torch.float64)
    return float(w @ mean) * s.y_scale, math.sqrt(float(w @ cov @ w)) * s.y_scale


def test_without_comparisons_the_surface_is_unchanged():
    pairs, scores = _data()
    plain = fit_surrogate(pairs, scores, BOUNDS)
    empty = fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([]))
    q = BOUNDS.integer_grid(10)
    for a, b in zip(plain.posterior(q), empty.posterior(q), strict=True):
        np.testing.assert_array_equal(a, b)
    assert empty.observed is None


def test_one_preference_gives_the_exact_posterior_moments_of_the_difference():
    """With one probit site EP is exact in the moments of d = f(a) - f(b): they equal those
    of cavity x Phi(d / s), integrated numerically here."""
    pairs, scores = _data()
    plain = fit_surrogate(pairs, scores, BOUNDS)
    m0, sd0 = _difference(plain)
    s = PREFERENCE_SD * plain.y_scale
    d = np.linspace(m0 - 12 * sd0, m0 + 12 * sd0, 200_001)
    from scipy.stats import norm

    w = norm.pdf(d, m0, sd0) * norm.cdf(d / s)
    w /= w.sum()
    exact_mean = float((w * d).sum())
    exact_sd = math.sqrt(float((w * (d - exact_mean) ** 2).sum()))
    pref = fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([(A, B, False)]))
    m1, sd1 = _difference(pref)
    assert m1 == pytest.approx(exact_mean, rel=1e-4, abs=1e-6)
    assert sd1 == pytest.approx(exact_sd, rel=1e-4)
    assert m1 > m0 and sd1 < sd0  # the patient felt a better: f(a) - f(b) moves up


def test_repeated_preferences_keep_moving_the_surface_and_same_pulls_together():
    pairs, scores = _data()
    means = []
    for k in range(4):
        s = fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([(A, B, False)] * k))
        means.append(_difference(s)[0])
    assert all(b > a for a, b in zip(means, means[1:], strict=False))
    plain = fit_surrogate(pairs, scores, BOUNDS)
    m0, sd0 = _difference(plain, (40, 20), (20, 40))
    same = fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([((40, 20), (20, 40), True)]))
    m1, sd1 = _difference(same, (40, 20), (20, 40))
    assert abs(m1) < abs(m0) and sd1 < sd0


def test_strong_preferences_change_the_recommendation():
    """The episodes say (30, 40) is best; the patient felt (20, 20) better than every other
    recorded pair, three times: the recommendation follows the patient."""
    pairs, scores = _data()
    before = assess(fit_surrogate(pairs, scores, BOUNDS)).recommended
    others = {tuple(p) for p in pairs.tolist()} - {(20.0, 20.0)}
    felt = [((20, 20), o, False) for o in sorted(others)] * 3
    after = assess(fit_surrogate(pairs, scores, BOUNDS, Comparisons.of(felt))).recommended
    assert before != (20, 20) and after == (20, 20)


def test_the_botorch_model_answers_the_same_posterior_in_batches():
    pairs, scores = _data()
    s = fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([(A, B, False), ((30, 30), A, True)]))
    pts = np.array([(20, 20), (35, 45), (50, 12)], dtype=float)
    mean, cov = s._joint(pts)
    x = torch.as_tensor(BOUNDS.normalise(pts), dtype=torch.float64)
    post = s.model.posterior(torch.stack([x, x]))  # a batch of two
    assert post.mean.shape == (2, 3, 1)
    np.testing.assert_allclose(post.mean[1, :, 0].numpy(), mean.numpy(), rtol=1e-10)
    np.testing.assert_allclose(
        post.distribution.covariance_matrix[0].numpy(), cov.numpy(), atol=1e-6
    )
    marg_mean, marg_sd = s.posterior(pts)
    np.testing.assert_allclose(marg_mean, mean.numpy() * s.y_scale + s.y_mean, rtol=1e-10)
    np.testing.assert_allclose(marg_sd, np.sqrt(np.diag(cov.numpy())) * s.y_scale, rtol=1e-6)


def test_bad_comparisons_are_refused():
    with pytest.raises(ValueError, match="itself"):
        Comparisons.of([(A, A, False)])
    with pytest.raises(ValueError, match="non-finite"):
        Comparisons.of([(A, (math.nan, 20), False)])
    pairs, scores = _data()
    with pytest.raises(ValueError, match="outside the bounds"):
        fit_surrogate(pairs, scores, BOUNDS, Comparisons.of([(A, (70, 20), False)]))


def test_the_question_is_the_eubo_pair_among_the_unsure_ones_a_new_one_first():
    from models.comparisons import question

    rng = np.random.default_rng(0)
    pts = np.array([(20, 20), (30, 30), (40, 40), (50, 50)], dtype=float)
    # 0 and 1 close (unsure), 2 far below but very uncertain, 3 sure and worst
    f = np.stack(
        [
            rng.normal(1.0, 0.1, 4000),
            rng.normal(0.95, 0.1, 4000),
            rng.normal(0.5, 1.0, 4000),
            rng.normal(-3.0, 0.01, 4000),
        ],
        axis=1,
    )
    q = question(f, pts)
    eubo = {
        (i, j): np.maximum(f[:, i], f[:, j]).mean()
        for i in range(4)
        for j in range(i + 1, 4)
        if 0.1 < (f[:, j] > f[:, i]).mean() < 0.9
    }
    i, j = max(eubo, key=eubo.get)
    assert (q.a, q.b) == (tuple(map(int, pts[i])), tuple(map(int, pts[j])))
    assert q.eubo == pytest.approx(eubo[(i, j)])
    # once asked, another unsure pair comes first
    asked = {frozenset({tuple(map(float, pts[i])), tuple(map(float, pts[j]))})}
    again = question(f, pts, asked)
    assert {again.a, again.b} != {q.a, q.b}
    # nothing unsure: no question
    sure = np.stack([rng.normal(1.0, 0.01, 500), rng.normal(-1.0, 0.01, 500)], axis=1)
    assert question(sure, pts[:2]) is None
    assert question(f[:, :1], pts[:1]) is None
