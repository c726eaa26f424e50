"""The pair surrogate and its uncertainty (models/surrogate.py)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from models import surrogate as S

PAPER = ((20, 50), (20, 50))
GRID = np.arange(20, 51, 5, dtype=float)
PAIRS = np.array([(b, t) for b in GRID for t in GRID])


@pytest.fixture(autouse=True)
def one_torch_thread():
    # the machine is shared; one thread is also what the job engine runs with
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def random_problem(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A smooth random function on the paper grid, best - median = 1, and a per-episode noise sd.

    A squared-exponential GP draw with a random lengthscale (0.3..0.8 of the
    box); noise sd 0.3..0.6 of the best-minus-median gap, as the simulator's
    patients show (typical 0.52, weak triceps 0.31, spastic 0.30).
    """
    x = (PAIRS - 20.0) / 30.0
    ls = rng.uniform(0.3, 0.8)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    k = np.exp(-0.5 * d2 / ls**2) + 1e-8 * np.eye(len(x))
    f = np.linalg.cholesky(k) @ rng.normal(size=len(x))
    return f / (f.max() - np.median(f)), float(rng.uniform(0.3, 0.6))


def sweep(f: np.ndarray, sd: float, reps: int, rng: np.random.Generator):
    pairs = np.repeat(PAIRS, reps, axis=0)
    return pairs, np.repeat(f, reps) + rng.normal(0.0, sd, len(pairs))


# --------------------------------------------------------------------------- input


def test_bounds_forms_and_errors():
    a = S.Bounds.parse(((20, 50), (10, 60)))
    b = S.Bounds.parse({"biceps": [20, 50], "triceps": [10, 60]})
    assert a == b and a.as_dict() == {"biceps": [20, 50], "triceps": [10, 60]}
    assert len(a.integer_grid()) == 31 * 51
    for bad, word in [
        (((50, 20), (10, 60)), "lo < hi"),
        (((20, 50.5), (10, 60)), "integers"),
        (((20, 50), (10, 160)), "lo < hi"),
        ({"biceps": [20, 50]}, "triceps"),
        (((20, 50),), "biceps"),
    ]:
        with pytest.raises(ValueError, match=word):
            S.Bounds.parse(bad)


def test_bad_data_names_what_is_wrong():
    with pytest.raises(ValueError, match="shape"):
        S.fit_surrogate(np.zeros((3, 3)), np.zeros(3), PAPER)
    with pytest.raises(ValueError, match="one score per episode"):
        S.fit_surrogate(np.full((3, 2), 30.0), np.zeros(2), PAPER)
    with pytest.raises(ValueError, match="outside the bounds"):
        S.fit_surrogate([[30, 30], [55, 30]], [0.0, 1.0], PAPER)
    with pytest.raises(ValueError, match="non-finite"):
        S.fit_surrogate([[30, 30], [35, 30]], [0.0, math.nan], PAPER)
    s = S.fit_surrogate([[30, 30]], [1.0], PAPER)
    with pytest.raises(ValueError, match="outside the bounds"):
        s.posterior([[19, 30]])


def test_importing_the_modules_does_not_import_botorch():
    code = (
        "import sys, models.surrogate, models.proposals; "
        "assert 'botorch' not in sys.modules and 'gpytorch' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------- the fit


def test_pooled_likelihood_equals_the_gp_on_every_episode():
    from torch.distributions import MultivariateNormal

    rng = np.random.default_rng(3)
    pairs = np.repeat(rng.integers(20, 51, (12, 2)).astype(float), rng.integers(1, 5, 12), axis=0)
    z = rng.normal(size=len(pairs))
    bounds = S.Bounds.parse(PAPER)
    uniq, inv, counts = np.unique(pairs, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    zbar = np.bincount(inv, weights=z) / counts
    ss = float(((z - zbar[inv]) ** 2).sum())
    h = S.Hyperparameters(lengthscale=(0.3, 0.6), outputscale=0.8, noise=0.2, mean=0.1)
    theta = torch.tensor([math.log(0.3), math.log(0.6), math.log(0.8), math.log(0.2), 0.1])
    pooled = float(
        S._neg_log_marginal(
            theta.double(),
            S._Pooled(
                torch.tensor(bounds.normalise(uniq)),
                torch.tensor(zbar),
                torch.tensor(counts, dtype=torch.float64),
                ss,
                len(z),
            ),
        )
    )
    x_all = torch.tensor(bounds.normalise(pairs))
    cov = S._kernel(h)(x_all).to_dense() + 0.2 * torch.eye(len(z), dtype=torch.float64)
    mvn = MultivariateNormal(torch.full((len(z),), 0.1, dtype=torch.float64), cov)
    assert pooled == pytest.approx(-float(mvn.log_prob(torch.tensor(z)).detach()), abs=1e-5)


def test_zero_episodes_is_the_prior():
    s = S.fit_surrogate(np.zeros((0, 2)), np.zeros(0), PAPER)
    mean, sd = s.posterior([[25, 25], [40, 30]])
    assert np.allclose(mean, 0.0)
    assert np.allclose(sd, math.sqrt(S.PRIORS["outputscale"][0]))
    assert s.model is None
    with pytest.raises(ValueError, match="no episodes"):
        S.assess(s)


@pytest.mark.parametrize(
    "pairs,scores",
    [
        ([[30, 40]], [0.7]),
        ([[30, 40]] * 5, [0.1, 0.5, 0.3, 0.2, 0.4]),
        (PAIRS, np.full(49, 0.25)),
    ],
    ids=["one episode", "all at one pair", "constant scores"],
)
def test_degenerate_inputs_are_answered(pairs, scores):
    s = S.fit_surrogate(pairs, scores, PAPER)
    mean, sd = s.posterior(PAIRS)
    assert np.all(np.isfinite(mean)) and np.all(sd >= 0) and np.all(np.isfinite(sd))
    a = S.assess(s, seed=1)
    assert a.delta >= 0
    assert 0.0 <= a.confidence <= S.UNREPLICATED_CAP
    if len(np.unique(np.asarray(pairs), axis=0)) == 1:
        assert a.recommended == (30, 40)
        # one recorded pair inside wider bounds: every side can be extended
        assert {(e.muscle, e.side) for e in a.edge} == {
            ("biceps", "below"),
            ("biceps", "above"),
            ("triceps", "below"),
            ("triceps", "above"),
        }
        assert "edge" in a.flags
    else:
        assert np.allclose(mean, 0.25, atol=1e-6)


def test_answers_unrecorded_pairs_sharing_strength_between_neighbours():
    rng = np.random.default_rng(0)
    # a ridge along biceps 40; nothing recorded at (40, 35) or (25, 35)
    pairs = np.array([(b, t) for b in GRID for t in (20.0, 30.0, 40.0, 50.0)])
    f = 1.0 - ((pairs[:, 0] - 40.0) / 15.0) ** 2
    s = S.fit_surrogate(pairs, f + rng.normal(0, 0.05, len(f)), PAPER)
    mean, sd = s.posterior([[40, 35], [20, 35]])
    assert mean[0] > mean[1] + 0.5
    assert mean[0] == pytest.approx(1.0, abs=0.2)
    assert np.all(sd > 0)


def test_repeats_narrow_the_pair_and_the_noise_is_learned():
    rng = np.random.default_rng(1)
    f = lambda p: -(((p[:, 0] - 30) / 20) ** 2) - ((p[:, 1] - 40) / 20) ** 2  # noqa: E731
    sds = []
    for reps in (1, 8):
        pairs = np.repeat(PAIRS, reps, axis=0)
        s = S.fit_surrogate(pairs, f(pairs) + rng.normal(0, 0.2, len(pairs)), PAPER)
        sds.append(float(s.posterior([[30, 40]])[1][0]))
        if reps == 8:
            assert s.noise_sd == pytest.approx(0.2, rel=0.2)
    assert sds[1] < sds[0] / 2


def test_many_irregular_pairs_are_pooled_and_still_answer():
    rng = np.random.default_rng(2)
    pairs = rng.integers(10, 66, (400, 2)).astype(float)
    y = -(((pairs[:, 0] - 30) / 20) ** 2) + rng.normal(0, 0.2, 400)
    s = S.fit_surrogate(pairs, y, ((10, 65), (10, 65)))
    assert len(s.inputs) <= S.MAX_INPUTS < len(s.pairs)
    assert s.input_counts.sum() == 400 == s.counts.sum()
    a = S.assess(s)
    assert len(a.pairs) <= (S.MAX_AXIS_VALUES + 2) ** 2
    assert abs(a.recommended[0] - 30) <= 8


def test_samples_are_deterministic_for_a_seed_and_joint():
    rng = np.random.default_rng(4)
    f, sd = random_problem(rng)
    s = S.fit_surrogate(*sweep(f, sd, 2, rng), PAPER)
    a = s.sample(PAIRS, 256, seed=7)
    assert a.shape == (256, 49)
    assert np.array_equal(a, s.sample(PAIRS, 256, seed=7))
    assert not np.array_equal(a, s.sample(PAIRS, 256, seed=8))
    # neighbours move together: strongly correlated samples
    i, j = 24, 25  # (35, 35) and (35, 40)
    assert np.corrcoef(a[:, i], a[:, j])[0, 1] > 0.5
    mean, _ = s.posterior(PAIRS)
    assert np.allclose(a.mean(axis=0), mean, atol=0.15)
    assert S.assess(s, seed=3) == S.assess(s, seed=3)


# --------------------------------------------------------------------------- uncertainty


def test_assessment_fields_on_a_peaked_function():
    rng = np.random.default_rng(5)
    f = 1.0 - ((PAIRS[:, 0] - 35) / 12) ** 2 - ((PAIRS[:, 1] - 25) / 12) ** 2
    pairs, y = sweep(f, 0.05, 4, rng)
    s = S.fit_surrogate(pairs, y, PAPER)
    a = S.assess(s, seed=0)
    assert a.recommended == (35, 25)
    rec_means, _ = s.posterior(s.pairs)
    assert a.delta == pytest.approx(0.05 * (rec_means.max() - np.median(rec_means)))
    assert a.delta > 0
    assert a.confidence > S.UNREPLICATED_CAP and not a.confidence_capped  # repeats: no cap
    assert a.gap is not None and a.runner_up not in (None, a.recommended)
    assert a.gap.ci_low <= a.gap.mean <= a.gap.ci_high
    assert a.score.ci_low < a.score.mean < a.score.ci_high
    assert sum(p.p_best for p in a.pairs) == pytest.approx(1.0)
    best = next(p for p in a.pairs if (p.biceps_threshold, p.triceps_threshold) == (35, 25))
    assert best.p_within_delta == a.confidence and best.episodes == 4
    assert a.flags == [] and not a.flat and not a.thin


def test_edge_flag_says_which_muscle_and_side():
    rng = np.random.default_rng(6)
    f = (PAIRS[:, 1] - 20) / 30.0  # better with more triceps threshold
    pairs, y = sweep(f, 0.05, 2, rng)
    s = S.fit_surrogate(pairs, y, ((10, 65), (10, 65)))
    a = S.assess(s)
    assert a.recommended[1] == 50
    assert "edge" in a.flags
    assert [(e.muscle, e.side, e.value) for e in a.edge if e.muscle == "triceps"] == [
        ("triceps", "above", 50)
    ]
    assert any("record triceps above 50" in m for m in a.messages)
    # the candidates beyond the recorded range carry the doubt
    assert a.confidence < 0.9
    # at the bounds there is nothing to record beyond: no edge flag
    assert "edge" not in S.assess(S.fit_surrogate(pairs, y, PAPER)).flags


def test_thin_and_flat_flags():
    rng = np.random.default_rng(7)
    pairs = np.array([[20, 20], [20, 50], [50, 20], [50, 50], [35, 35]], dtype=float)
    y = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    a = S.assess(S.fit_surrogate(pairs, y, PAPER))
    assert a.recommended == (35, 35) and a.thin and "thin" in a.flags
    flat = PAIRS
    y = rng.normal(0, 0.1, (4, 49)).reshape(-1)
    s = S.fit_surrogate(np.repeat(flat[None], 4, 0).reshape(-1, 2), y, PAPER)
    a = S.assess(s, min_delta=0.1)
    assert a.flat and "flat" in a.flags
    assert sum(p.p_within_delta >= 0.5 for p in a.pairs) >= 3


def test_confidence_stays_at_or_below_0_6_with_one_episode_per_pair():
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        f, sd = random_problem(rng)
        a = S.assess(S.fit_surrogate(*sweep(f, sd, 1, rng), PAPER), seed=seed)
        assert a.confidence <= 0.6, (seed, a.confidence)
    # also on the sharpest function there is: one clean peak, little noise
    rng = np.random.default_rng(0)
    f = np.where((PAIRS == [35, 35]).all(axis=1), 1.0, 0.0)
    a = S.assess(S.fit_surrogate(*sweep(f, 0.3, 1, rng), PAPER))
    assert a.confidence <= 0.6


@pytest.mark.slow
@pytest.mark.parametrize("reps", [1, 4])
def test_p_within_delta_is_calibrated(reps):
    """Share of recommendations truly within delta of the true best vs the mean stated confidence."""
    n = 80
    conf, hit = [], []
    for i in range(n):
        rng = np.random.default_rng(10_000 * reps + i)
        f, sd = random_problem(rng)
        a = S.assess(S.fit_surrogate(*sweep(f, sd, reps, rng), PAPER), n_samples=1024, seed=i)
        b, t = a.recommended
        j = int(np.flatnonzero((PAIRS[:, 0] == b) & (PAIRS[:, 1] == t))[0])
        conf.append(a.confidence)
        hit.append(f[j] >= f.max() - a.delta)
    stated, observed = float(np.mean(conf)), float(np.mean(hit))
    print(f"reps={reps}: mean confidence {stated:.3f}, share truly within delta {observed:.3f}")
    assert abs(stated - observed) <= 0.15


def test_recommendation_may_leave_the_recorded_range_when_told():
    rng = np.random.default_rng(8)
    f = (PAIRS[:, 1] - 20) / 30.0
    s = S.fit_surrogate(*sweep(f, 0.05, 2, rng), ((10, 65), (10, 65)))
    inside = S.assess(s)
    outside = S.assess(s, within_recorded=False)
    assert inside.recommended[1] == 50
    assert outside.recommended[1] > 50  # the trend goes on beyond what was recorded
    assert all(
        p.in_recorded_range == (20 <= p.biceps_threshold <= 50 and 20 <= p.triceps_threshold <= 50)
        for p in inside.pairs
    )
    assert any(not p.in_recorded_range for p in inside.pairs)


def test_the_fits_matern_is_gpytorchs():
    """The fit's written-out Matern 5/2 (kept for speed) is GPyTorch's MaternKernel(nu=2.5)."""
    from gpytorch.kernels import MaternKernel

    x = torch.rand(30, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    ls = torch.tensor([0.3, 0.7], dtype=torch.float64)
    k = MaternKernel(nu=2.5, ard_num_dims=2).to(torch.float64)
    k.lengthscale = ls[None]
    with torch.no_grad():
        ref = k(x).to_dense()
    assert torch.allclose(S._matern52(x / ls), ref, rtol=0, atol=1e-12)
