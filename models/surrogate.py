"""The value of holding a static threshold pair, with honest uncertainty (spec: docs/design/outcomes.md).

Input is plain arrays: recorded ``pairs [n, 2]`` in device units (biceps,
triceps thresholds), one per-episode ``scores [n]`` each (higher is better) and
the threshold ``bounds``.  Episodes recorded at the same pair are repeated noisy
observations of that pair's value.

Surrogate (``fit_surrogate``)
    A Gaussian process over (biceps, triceps): constant mean, Matern 5/2 kernel
    with one lengthscale per muscle, homoscedastic episode noise ``sigma^2``
    learned from the data.  Inputs are normalised to the bounds (0..1), scores
    standardised with the episodes' own mean and standard deviation (only to
    condition the numerics: every answer is returned in score units).
    Episodes are pooled per pair: the GP sees each pair's mean with noise
    ``sigma^2 / n_i`` and the within-pair scatter enters the marginal likelihood
    exactly (``-(N - m)/2 log(2 pi sigma^2) - SS_within / (2 sigma^2)``), so the
    fit is that of the GP on every episode while costing ``m`` unique pairs, not
    ``N`` episodes.  Hyperparameters are the posterior mode under weak priors
    (lengthscale, signal and noise; see ``PRIORS``).  The noise prior is what
    keeps a one-episode-per-pair sweep honest: without repeats the within-pair
    scatter says nothing and the data alone would happily interpolate.
    Past ``MAX_INPUTS`` distinct pairs (an irregular adaptive design) episodes
    are pooled into lattice cells first (``_pool``).
    The fitted model is a BoTorch ``SingleTaskGP`` with the noise fixed at
    ``sigma^2 / n_i`` (``PairSurrogate.model``), so the proposals' acquisition
    runs on exactly this surrogate.

Uncertainty (``assess``)
    From joint posterior samples over the candidate pairs (by default the
    lattice spanned by the recorded biceps and triceps values, e.g. the paper's
    7 x 7 grid): ``delta = 0.05 * (best - median)`` of the posterior means over
    the recorded pairs (a positive gap on a higher-is-better score, floored at
    ``min_delta``); per pair ``p_best`` and ``p_within_delta``
    (``P(f(pair) >= max f - delta)``); the recommended pair is the argmax of the
    posterior mean; the gap to the runner-up with its 95% interval;
    ``confidence`` = ``p_within_delta`` of the recommended pair, held at
    ``UNREPLICATED_CAP`` (0.6) while fewer than ``MIN_REPLICATE_DF`` repeat
    episodes measure the episode noise (the product's rule for one episode per
    pair: the noise then rests on the prior alone); flags ``flat``
    (three or more pairs with ``p_within_delta >= 0.5``), ``edge`` (the best lies
    on the edge of the recorded range) and ``thin`` (fewer than two episodes at
    or next to the pair; next to = the four neighbouring lattice points).

BoTorch and GPyTorch are imported inside the functions that need them, so
importing this module stays cheap (the web process imports ``models``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import torch

from models.comparisons import Comparisons, LinearObservations, condition
from models.comparisons import model as comparisons_model

DTYPE = torch.float64
DEFAULT_SAMPLES = 2048
CI_LEVEL = 0.95
DELTA_FRACTION = 0.05
FLAT_MIN_PAIRS = 3
THIN_MIN_EPISODES = 2
UNREPLICATED_CAP = 0.6  # confidence ceiling while too few repeats measure the episode noise
MIN_REPLICATE_DF = 5  # episodes beyond the first at their pair, summed over pairs
MAX_INPUTS = 100  # distinct GP inputs before episodes are pooled (see _pool)
MAX_AXIS_VALUES = 15  # candidate lattice values per muscle in assess
DEFAULT_SPACING = 5.0  # threshold units, the paper grid's step

# Weak priors on the normalised / standardised scale (log-normal: median, log-sd).
# lengthscale: median 0.5 of the bounds' width; signal variance: median 0.5 of
# the episodes' variance; noise variance: median 0.3 of it (real episodes: per-
# episode noise sd about 0.3..0.6 of the best-minus-median gap, see the ADR).
PRIORS: dict[str, tuple[float, float]] = {
    "lengthscale": (0.5, 0.6),
    "outputscale": (0.5, 1.0),
    "noise": (0.3, 0.7),
}
MEAN_PRIOR_SD = 1.0
FIT_STARTS = (0.25, 0.5, 1.0)  # starting lengthscales; the best posterior mode wins
JITTER = 1e-8
SAMPLE_JITTER = 1e-6  # relative to the mean posterior variance


# --------------------------------------------------------------------------- input


@dataclass(frozen=True)
class Bounds:
    """Integer threshold bounds, inclusive, in device units (0..100)."""

    biceps: tuple[int, int]
    triceps: tuple[int, int]

    @classmethod
    def parse(cls, value: Any) -> Bounds:
        """From a ``Bounds``, ``((lo, hi), (lo, hi))`` or ``{"biceps": [lo, hi], "triceps": [lo, hi]}``."""
        if isinstance(value, Bounds):
            return value
        if isinstance(value, dict):
            missing = {"biceps", "triceps"} - set(value)
            if missing:
                raise ValueError(f"bounds missing {sorted(missing)}")
            raw = [value["biceps"], value["triceps"]]
        else:
            raw = list(value)
            if len(raw) != 2:
                raise ValueError("bounds must be (biceps (lo, hi), triceps (lo, hi))")
        out = []
        for name, pair in zip(("biceps", "triceps"), raw, strict=True):
            lo_hi = list(pair)
            if len(lo_hi) != 2:
                raise ValueError(f"bounds for {name} must be [lo, hi]")
            lo, hi = lo_hi
            for v in (lo, hi):
                if not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(
                    float(v)
                ):
                    raise ValueError(f"bounds for {name} must be finite numbers, got {lo_hi}")
                if float(v) != int(v):
                    raise ValueError(f"bounds for {name} must be integers, got {lo_hi}")
            lo_i, hi_i = int(lo), int(hi)
            if not 0 <= lo_i < hi_i <= 100:
                raise ValueError(f"bounds for {name} must satisfy 0 <= lo < hi <= 100, got {lo_hi}")
            out.append((lo_i, hi_i))
        return cls(biceps=out[0], triceps=out[1])

    def as_array(self) -> np.ndarray:
        return np.array([self.biceps, self.triceps], dtype=float)  # [2, (lo, hi)]

    def normalise(self, pairs: np.ndarray) -> np.ndarray:
        b = self.as_array()
        return (np.asarray(pairs, dtype=float) - b[:, 0]) / (b[:, 1] - b[:, 0])

    def integer_grid(self, step: int = 1) -> np.ndarray:
        """Every integer pair (step ``step``) inside the bounds: ``[k, 2]``, biceps-major."""
        if step < 1:
            raise ValueError("step must be a positive integer")
        gb = np.arange(self.biceps[0], self.biceps[1] + 1, step)
        gt = np.arange(self.triceps[0], self.triceps[1] + 1, step)
        return np.array([(b, t) for b in gb for t in gt], dtype=float)

    def contains(self, pairs: np.ndarray) -> np.ndarray:
        p = np.asarray(pairs, dtype=float).reshape(-1, 2)
        b = self.as_array()
        return np.all((p >= b[:, 0]) & (p <= b[:, 1]), axis=1)

    def as_dict(self) -> dict[str, list[int]]:
        return {"biceps": list(self.biceps), "triceps": list(self.triceps)}


def check_data(pairs: Any, scores: Any, bounds: Bounds) -> tuple[np.ndarray, np.ndarray]:
    """Validated copies of ``pairs [n, 2]`` and ``scores [n]``; a clear ``ValueError`` otherwise."""
    p = np.asarray(pairs, dtype=float)
    s = np.asarray(scores, dtype=float)
    if p.size == 0 and s.size == 0:
        return np.zeros((0, 2)), np.zeros(0)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"pairs must have shape (n, 2) (biceps, triceps), got {p.shape}")
    if s.ndim != 1:
        raise ValueError(f"scores must have shape (n,), got {s.shape}")
    if p.shape[0] != s.shape[0]:
        raise ValueError(f"{p.shape[0]} pairs but {s.shape[0]} scores: one score per episode")
    if not np.all(np.isfinite(p)):
        raise ValueError("pairs contain a non-finite threshold")
    if not np.all(np.isfinite(s)):
        bad = int(np.flatnonzero(~np.isfinite(s))[0])
        raise ValueError(f"scores contain a non-finite value (episode {bad})")
    inside = bounds.contains(p)
    if not np.all(inside):
        i = int(np.flatnonzero(~inside)[0])
        raise ValueError(
            f"pair ({p[i, 0]:g}, {p[i, 1]:g}) of episode {i} lies outside the bounds "
            f"biceps {list(bounds.biceps)}, triceps {list(bounds.triceps)}"
        )
    return p.copy(), s.copy()


# --------------------------------------------------------------------------- surrogate


@dataclass(frozen=True)
class Hyperparameters:
    """On the normalised inputs / standardised scores."""

    lengthscale: tuple[float, float]  # biceps, triceps (fractions of the bounds' width)
    outputscale: float  # signal variance
    noise: float  # per-episode noise variance
    mean: float  # constant mean


@dataclass
class PairSurrogate:
    """A fitted GP over threshold pairs; answers in score units."""

    bounds: Bounds
    pairs: np.ndarray  # unique recorded pairs [m, 2]
    counts: np.ndarray  # episodes at each [m]
    pair_means: np.ndarray  # mean score at each [m] (score units)
    inputs: np.ndarray  # the GP's inputs [g, 2]: the recorded pairs, pooled when many (see fit)
    input_counts: np.ndarray  # episodes behind each input [g]
    input_means: np.ndarray  # their mean score [g] (score units)
    n_episodes: int
    y_mean: float
    y_scale: float
    hyper: Hyperparameters
    comparisons: Comparisons | None = None  # what the patient felt (models.comparisons)
    _model: Any = field(default=None, repr=False)
    _observed: LinearObservations | None = field(default=None, repr=False)

    @property
    def replicate_df(self) -> int:
        """Episodes beyond the first at their pair: what measures the episode noise directly."""
        return int(self.n_episodes - len(self.counts))

    @property
    def noise_sd(self) -> float:
        """Per-episode noise standard deviation in score units."""
        return math.sqrt(self.hyper.noise) * self.y_scale

    @property
    def model(self) -> Any:
        """The BoTorch model (normalised inputs, standardised outcomes); None without data:
        a ``SingleTaskGP``, or with comparisons the GP conditioned on them too
        (``models.comparisons.model``)."""
        if self._model is None and self.n_episodes > 0:
            observed = self.observed
            self._model = _build_model(self) if observed is None else comparisons_model(observed)
        return self._model

    @property
    def observed(self) -> LinearObservations | None:
        """With comparisons: the GP conditioned on the episodes and on them (None without)."""
        if self._observed is None and self.comparisons is not None and self.n_episodes > 0:
            c = self.comparisons
            self._observed = condition(
                _kernel(self.hyper),
                self.hyper.mean,
                torch.as_tensor(self.bounds.normalise(self.inputs), dtype=DTYPE),
                torch.as_tensor((self.input_means - self.y_mean) / self.y_scale, dtype=DTYPE),
                torch.as_tensor(self.hyper.noise / self.input_counts, dtype=DTYPE),
                c,
                torch.as_tensor(self.bounds.normalise(c.points()), dtype=DTYPE),
            )
        return self._observed

    def episodes_at(self, pairs: np.ndarray) -> np.ndarray:
        """Episodes recorded at each of ``pairs [k, 2]``."""
        p = np.asarray(pairs, dtype=float).reshape(-1, 2)
        lookup = {
            (float(a), float(b)): int(c) for (a, b), c in zip(self.pairs, self.counts, strict=True)
        }
        return np.array([lookup.get((float(a), float(b)), 0) for a, b in p], dtype=int)

    def _joint(self, points: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent posterior mean [k] and covariance [k, k], standardised units."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x = torch.as_tensor(self.bounds.normalise(pts), dtype=DTYPE)
        if self.n_episodes == 0:
            kern = _kernel(self.hyper)
            with torch.no_grad():
                cov = kern(x).to_dense()
            return torch.full((len(pts),), self.hyper.mean, dtype=DTYPE), cov
        with torch.no_grad():
            if self.observed is not None:
                return self.observed.joint(x)
            post = self.model.posterior(x)
            mvn = post.distribution
            return mvn.mean.reshape(-1), mvn.covariance_matrix.reshape(len(pts), len(pts))

    def _marginal(self, points: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent posterior mean and variance [k], standardised units (no k x k covariance)."""
        if self.n_episodes == 0:
            return self._joint(points)[0], torch.full(
                (len(points),), self.hyper.outputscale, dtype=DTYPE
            )
        x = torch.as_tensor(self.bounds.normalise(points), dtype=DTYPE)
        with torch.no_grad():
            if self.observed is not None:
                return self.observed.marginal(x)
            post = self.model.posterior(x)
            return post.mean.reshape(-1), post.variance.reshape(-1)

    def posterior(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and sd of the pair value at ``points [k, 2]`` (score units).

        ``points`` must lie inside the bounds; any point in the box is answered,
        recorded or not (the sd is of the pair's value, not of one episode).
        """
        pts = self._check_points(points)
        mean, var = self._marginal(pts)
        sd = torch.sqrt(torch.clamp(var, min=0.0))
        return (
            mean.numpy() * self.y_scale + self.y_mean,
            sd.numpy() * self.y_scale,
        )

    def sample(self, points: Any, n_samples: int = DEFAULT_SAMPLES, seed: int = 0) -> np.ndarray:
        """Joint posterior samples of the pair values: ``[n_samples, k]`` (score units), seeded."""
        if n_samples < 1:
            raise ValueError("n_samples must be at least 1")
        pts = self._check_points(points)
        mean, cov = self._joint(pts)
        import warnings

        from linear_operator.utils.cholesky import psd_safe_cholesky

        # neighbouring candidates are nearly collinear: a relative jitter, raised when needed
        jitter = SAMPLE_JITTER * float(torch.diagonal(cov).mean().clamp(min=1e-12))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*not p.d.*")
            chol = psd_safe_cholesky(cov + jitter * torch.eye(len(pts), dtype=DTYPE), max_tries=6)
        gen = torch.Generator().manual_seed(int(seed))
        z = torch.randn(n_samples, len(pts), generator=gen, dtype=DTYPE)
        f = mean[None, :] + z @ chol.T
        return f.numpy() * self.y_scale + self.y_mean

    def _check_points(self, points: Any) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.shape == (2,):
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
            raise ValueError(f"points must have shape (k, 2) with k >= 1, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points contain a non-finite threshold")
        inside = self.bounds.contains(pts)
        if not np.all(inside):
            i = int(np.flatnonzero(~inside)[0])
            raise ValueError(f"point ({pts[i, 0]:g}, {pts[i, 1]:g}) lies outside the bounds")
        return pts


def _lognormal_logpdf(x: torch.Tensor, median: float, sd: float) -> torch.Tensor:
    z = (torch.log(x) - math.log(median)) / sd
    return (-0.5 * z * z - torch.log(x)).sum()


def _kernel(h: Hyperparameters) -> Any:
    from gpytorch.kernels import MaternKernel, ScaleKernel

    k = ScaleKernel(MaternKernel(nu=2.5, ard_num_dims=2)).to(DTYPE)
    k.base_kernel.lengthscale = torch.tensor([h.lengthscale], dtype=DTYPE)
    k.outputscale = torch.tensor(h.outputscale, dtype=DTYPE)
    return k


def prior_hyperparameters() -> Hyperparameters:
    ls = PRIORS["lengthscale"][0]
    return Hyperparameters(
        lengthscale=(ls, ls),
        outputscale=PRIORS["outputscale"][0],
        noise=PRIORS["noise"][0],
        mean=0.0,
    )


def _scales(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(lengthscales, signal variance, noise variance) of ``theta``, clamped to sane ranges."""
    return (
        torch.exp(theta[:2]).clamp(1e-3, 1e3),
        torch.exp(theta[2]).clamp(1e-6, 1e3),
        torch.exp(theta[3]).clamp(1e-6, 1e3),
    )


class _Pooled(NamedTuple):
    """The scores pooled per input, all the marginal likelihood needs (exactly): the
    normalised inputs, their mean standardised scores and episode counts, the
    within-input sum of squares, and the number of episodes."""

    x: torch.Tensor
    ybar: torch.Tensor
    counts: torch.Tensor
    ss_within: float
    n_total: int


def _neg_log_posterior(theta: torch.Tensor, data: _Pooled) -> torch.Tensor:
    """Negative log posterior of ``theta = [log ls_b, log ls_t, log signal, log noise, mean]``."""
    ls, os_, nz = _scales(theta)
    log_prior = (
        _lognormal_logpdf(ls, *PRIORS["lengthscale"])
        + _lognormal_logpdf(os_, *PRIORS["outputscale"])
        + _lognormal_logpdf(nz, *PRIORS["noise"])
        - 0.5 * (theta[4] / MEAN_PRIOR_SD) ** 2
    )
    return _neg_log_marginal(theta, data) - log_prior


def _neg_log_marginal(theta: torch.Tensor, data: _Pooled) -> torch.Tensor:
    """``-log p(every episode's score | theta)`` computed from the pooled pairs (exact)."""
    x, ybar, counts, ss_within, n_total = data
    m = x.shape[0]
    ls, os_, nz = _scales(theta)
    mu = theta[4]
    k = os_ * _matern52(x / ls) + torch.diag(nz / counts) + JITTER * torch.eye(m, dtype=DTYPE)
    chol = torch.linalg.cholesky(k)
    r = (ybar - mu)[:, None]
    alpha = torch.cholesky_solve(r, chol)
    nll = 0.5 * (r * alpha).sum() + torch.log(torch.diagonal(chol)).sum()
    nll = nll + 0.5 * m * math.log(2 * math.pi)
    # the within-pair scatter: the GP on every episode factorises into this and the above
    # (the GP on every episode factorises exactly into the pooled GP and this term, up to
    # the constant -1/2 sum log n_i, which no hyperparameter moves)
    nll = nll + 0.5 * ((n_total - m) * torch.log(2 * math.pi * nz) + ss_within / nz)
    return nll + 0.5 * torch.log(counts).sum()


def _fit_hyperparameters(data: _Pooled) -> Hyperparameters:
    """Posterior mode of the pooled marginal likelihood (see module doc) under ``PRIORS``.

    L-BFGS from each of ``FIT_STARTS``; the lowest objective wins (deterministic).
    """
    best: tuple[float, Hyperparameters] | None = None
    for ls0 in FIT_STARTS:
        start = [
            math.log(ls0),
            math.log(ls0),
            math.log(PRIORS["outputscale"][0]),
            math.log(PRIORS["noise"][0]),
            float(data.ybar.mean()),
        ]
        theta = torch.tensor(start, dtype=DTYPE, requires_grad=True)
        opt = torch.optim.LBFGS([theta], lr=1.0, max_iter=200, line_search_fn="strong_wolfe")

        def closure(theta: torch.Tensor = theta, opt: torch.optim.LBFGS = opt) -> torch.Tensor:
            opt.zero_grad()
            loss = _neg_log_posterior(theta, data)
            loss.backward()
            return loss

        try:
            opt.step(closure)
            with torch.no_grad():
                loss = float(_neg_log_posterior(theta, data))
        except (RuntimeError, torch.linalg.LinAlgError):
            continue
        if not math.isfinite(loss):
            continue
        t = theta.detach()
        ls_fit, os_fit, nz_fit = _scales(t)
        h = Hyperparameters(
            lengthscale=(float(ls_fit[0]), float(ls_fit[1])),
            outputscale=float(os_fit),
            noise=float(nz_fit),
            mean=float(t[4]),
        )
        if best is None or loss < best[0]:
            best = (loss, h)
    if best is None:
        return prior_hyperparameters()
    return best[1]


def _matern52(x_scaled: torch.Tensor) -> torch.Tensor:
    """Matern 5/2 correlation of already-lengthscaled inputs (GPyTorch's ``MaternKernel(nu=2.5)``).

    Written out on purpose, next to the GPyTorch kernel the served model uses (``_kernel``):
    the fit evaluates it with its gradient a few hundred times, and GPyTorch's kernel with
    its backward costs twice as much (2.2-3.1 ms against 1.1-1.5 ms for 49 pairs; the
    whole fit 1.3-1.6x slower, for hyperparameters equal to 1e-15; ``bench/bench_surrogate_fit.py``,
    docs/benchmarks.md "models/: one place per concern").  ``test_surrogate`` checks the
    marginal likelihood against GPyTorch's kernel, so the two cannot drift apart.
    """
    d = torch.cdist(x_scaled, x_scaled)
    s5 = math.sqrt(5.0) * d
    return (1.0 + s5 + s5 * s5 / 3.0) * torch.exp(-s5)


def _pool(pairs: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Cell index of every episode: its own pair, or a coarser integer lattice when pairs are many.

    The GP costs the cube of its inputs; past ``MAX_INPUTS`` distinct pairs the
    episodes are pooled into cells of a lattice of step ``c`` (the smallest that
    leaves at most ``MAX_INPUTS`` occupied cells), each cell entering at the
    centroid of its episodes' pairs.  ``c`` stays far below the fitted
    lengthscales, so pooling moves the answer little; it only applies to
    irregular designs (an adaptive loop), never to a paper grid.
    """
    uniq, inverse = np.unique(pairs, axis=0, return_inverse=True)
    if len(uniq) <= MAX_INPUTS:
        return inverse.reshape(-1)
    lo = bounds.as_array()[:, 0]
    for c in range(2, 101):
        cells = np.floor((pairs - lo) / c).astype(int)
        uniq_c, inv_c = np.unique(cells, axis=0, return_inverse=True)
        if len(uniq_c) <= MAX_INPUTS:
            return inv_c.reshape(-1)
    return np.zeros(len(pairs), dtype=int)


def fit_surrogate(
    pairs: Any, scores: Any, bounds: Any, comparisons: Comparisons | None = None
) -> PairSurrogate:
    """Fit the pair surrogate to per-episode ``scores`` at ``pairs`` inside ``bounds``.

    Zero episodes give the prior; one episode, every episode at one pair and
    constant scores are all answered (the priors carry what the data cannot).
    ``comparisons`` (what the patient felt of two pairs, inside ``bounds``) condition the
    surface too (``models.comparisons``); the hyperparameters are the episodes' alone.
    """
    bnd = Bounds.parse(bounds)
    p, s = check_data(pairs, scores, bnd)
    if comparisons is not None:  # checked before the fit
        with_comparisons(_empty(bnd), comparisons)
    n = len(s)
    if n == 0:
        return _empty(bnd)
    uniq, inverse, counts = np.unique(p, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    y_mean = float(s.mean())
    y_scale = float(s.std())
    if not y_scale > 1e-12 * max(1.0, abs(y_mean)):
        y_scale = 1.0  # one episode or constant scores: no scale in the data
    z = (s - y_mean) / y_scale
    cell = _pool(p, bnd)
    g = int(cell.max()) + 1
    n_cell = np.bincount(cell, minlength=g).astype(float)
    zbar = np.bincount(cell, weights=z, minlength=g) / n_cell
    inputs = np.stack(
        [np.bincount(cell, weights=p[:, j], minlength=g) / n_cell for j in range(2)], axis=1
    )
    ss_within = float(((z - zbar[cell]) ** 2).sum())
    x = torch.as_tensor(bnd.normalise(inputs), dtype=DTYPE)
    hyper = _fit_hyperparameters(
        _Pooled(
            x,
            torch.as_tensor(zbar, dtype=DTYPE),
            torch.as_tensor(n_cell, dtype=DTYPE),
            ss_within,
            n,
        )
    )
    pair_means = np.bincount(inverse, weights=s, minlength=len(uniq)) / counts
    fitted = PairSurrogate(
        bounds=bnd,
        pairs=uniq,
        counts=counts.astype(int),
        pair_means=pair_means,
        inputs=inputs,
        input_counts=n_cell.astype(int),
        input_means=zbar * y_scale + y_mean,
        n_episodes=n,
        y_mean=y_mean,
        y_scale=y_scale,
        hyper=hyper,
    )
    return with_comparisons(fitted, comparisons)


def _empty(bnd: Bounds) -> PairSurrogate:
    """The prior: no episodes."""
    empty = np.zeros((0, 2))
    return PairSurrogate(
        bounds=bnd,
        pairs=empty,
        counts=np.zeros(0, dtype=int),
        pair_means=np.zeros(0),
        inputs=empty,
        input_counts=np.zeros(0, dtype=int),
        input_means=np.zeros(0),
        n_episodes=0,
        y_mean=0.0,
        y_scale=1.0,
        hyper=prior_hyperparameters(),
    )


def with_comparisons(surrogate: PairSurrogate, comparisons: Comparisons | None) -> PairSurrogate:
    """``surrogate`` (fitted to episodes) conditioned on ``comparisons`` instead of its own:
    what ``fit_surrogate(..., comparisons)`` answers for the same episodes (the
    hyperparameters are the episodes' alone), without fitting again."""
    from dataclasses import replace

    if comparisons is not None and len(comparisons) == 0:
        comparisons = None
    if comparisons is not None:
        outside = ~surrogate.bounds.contains(comparisons.points())
        if np.any(outside):
            q = comparisons.points()[int(np.flatnonzero(outside)[0])]
            raise ValueError(f"compared pair ({q[0]:g}, {q[1]:g}) lies outside the bounds")
    return replace(surrogate, comparisons=comparisons, _model=None, _observed=None)


def _build_model(s: PairSurrogate) -> Any:
    from botorch.models import SingleTaskGP
    from gpytorch.means import ConstantMean

    x = torch.as_tensor(s.bounds.normalise(s.inputs), dtype=DTYPE)
    y = torch.as_tensor((s.input_means - s.y_mean) / s.y_scale, dtype=DTYPE)[:, None]
    yvar = torch.as_tensor(s.hyper.noise / s.input_counts, dtype=DTYPE)[:, None]
    mean = ConstantMean().to(DTYPE)
    mean.constant = torch.tensor(s.hyper.mean, dtype=DTYPE)
    model = SingleTaskGP(
        x,
        y,
        train_Yvar=yvar,
        covar_module=_kernel(s.hyper),
        mean_module=mean,
        outcome_transform=None,
    )
    model.eval()
    return model


# --------------------------------------------------------------------------- uncertainty


@dataclass(frozen=True)
class Interval:
    mean: float
    ci_low: float
    ci_high: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "ci_low": self.ci_low, "ci_high": self.ci_high}


def interval(samples: np.ndarray, level: float = CI_LEVEL) -> Interval:
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [a, 1.0 - a])
    return Interval(float(np.mean(samples)), float(lo), float(hi))


@dataclass(frozen=True)
class PairEstimate:
    biceps_threshold: int
    triceps_threshold: int
    mean: float  # posterior mean of the pair's value (score units)
    sd: float
    p_best: float
    p_within_delta: float
    episodes: int  # recorded at the pair
    episodes_near: int  # at the pair and its four lattice neighbours
    thin: bool
    in_recorded_range: bool  # a pair the recommendation may be


@dataclass(frozen=True)
class EdgeNote:
    muscle: str  # "biceps" | "triceps"
    side: str  # "above" | "below"
    value: int  # the recorded extreme the best sits on
    can_extend: bool  # the bounds leave room beyond it
    message: str


@dataclass(frozen=True)
class Assessment:
    recommended: tuple[int, int]
    score: Interval  # value of the recommended pair (posterior samples)
    confidence: float  # p_within_delta of the recommended pair (capped, see confidence_capped)
    confidence_capped: bool  # too few repeats to measure the noise: capped at UNREPLICATED_CAP
    p_best: float  # of the recommended pair
    delta: float
    runner_up: tuple[int, int] | None
    gap: Interval | None  # value(recommended) - value(runner-up)
    pairs: list[PairEstimate]  # every candidate, in candidate order
    flat: bool
    edge: list[EdgeNote]
    thin: bool  # of the recommended pair
    flags: list[str]  # "flat" / "edge" / "thin", those that hold
    messages: list[str]  # the flags in plain words
    n_episodes: int
    noise_sd: float  # fitted per-episode noise sd (score units)
    n_samples: int
    seed: int

    def as_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


def _axis_values(surrogate: PairSurrogate, j: int, to_bounds: bool) -> np.ndarray:
    lo, hi = (surrogate.bounds.biceps, surrogate.bounds.triceps)[j]
    vals = np.unique(surrogate.pairs[:, j])
    if len(vals) > MAX_AXIS_VALUES:  # an irregular design: an even lattice over its range
        vals = np.unique(np.rint(np.linspace(vals[0], vals[-1], MAX_AXIS_VALUES)))
    if to_bounds:
        step = _axis_step(vals)
        below = np.arange(vals[0] - step, lo - 1e-9, -step)
        above = np.arange(vals[-1] + step, hi + 1e-9, step)
        vals = np.unique(np.concatenate([below, vals, above]))
    return vals


def _axis_step(vals: np.ndarray) -> float:
    return max(1.0, float(round(np.median(np.diff(vals))))) if len(vals) > 1 else DEFAULT_SPACING


def recorded_lattice(surrogate: PairSurrogate, *, to_bounds: bool = False) -> np.ndarray:
    """The lattice spanned by the recorded biceps values and the recorded triceps values: ``[k, 2]``.

    More than ``MAX_AXIS_VALUES`` distinct values on an axis (an irregular,
    adaptive design) give that many evenly spaced integers over the recorded
    range instead.  ``to_bounds`` extends each axis beyond, at the lattice's
    spacing (the median gap; ``DEFAULT_SPACING`` with a single value), out to
    the bounds: the pairs the best might be among, recorded or not.
    """
    gb = _axis_values(surrogate, 0, to_bounds)
    gt = _axis_values(surrogate, 1, to_bounds)
    return np.array([(b, t) for b in gb for t in gt], dtype=float)


def _near_counts(surrogate: PairSurrogate, cands: np.ndarray) -> np.ndarray:
    """Episodes at each candidate or next to it: recorded pairs within one lattice step along one axis
    (``|db| / step_b + |dt| / step_t <= 1``: on a regular grid, the pair and its four neighbours)."""
    steps = np.array([_axis_step(_axis_values(surrogate, j, False)) for j in range(2)])
    d = np.abs(cands[:, None, :] - surrogate.pairs[None, :, :]) / steps  # [k, m, 2]
    near = d.sum(axis=2) <= 1.0 + 1e-9
    return (near * surrogate.counts[None, :]).sum(axis=1).astype(int)


def assess(
    surrogate: PairSurrogate,
    candidates: Any = None,
    *,
    within_recorded: bool = True,
    min_delta: float = 0.0,
    n_samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
) -> Assessment:
    """Recommendation and its uncertainty over ``candidates [k, 2]``.

    Default candidates: ``recorded_lattice(surrogate, to_bounds=True)``, the
    recorded lattice extended to the bounds.  The recommendation is the
    candidate of highest posterior mean, among those inside the box spanned by
    the recorded pairs when ``within_recorded``; ``p_best`` and
    ``p_within_delta`` compare every candidate with the best of *all* of them,
    so a best pair on the edge of what was recorded is not called certain.
    ``min_delta`` (score units) floors ``delta`` so that a flat response, whose
    best-minus-median gap is noise, still has a meaningful tolerance (the
    objective sets it from its reference scales).
    """
    if surrogate.n_episodes == 0:
        raise ValueError("no episodes recorded: nothing to recommend yet")
    if min_delta < 0 or not math.isfinite(min_delta):
        raise ValueError("min_delta must be a finite number >= 0")
    if candidates is None:
        cands = recorded_lattice(surrogate, to_bounds=True)
    else:
        cands = np.unique(surrogate._check_points(candidates), axis=0)
    k = len(cands)
    if within_recorded:
        lo = surrogate.pairs.min(axis=0)
        hi = surrogate.pairs.max(axis=0)
        domain = np.all((cands >= lo) & (cands <= hi), axis=1)
        if not np.any(domain):
            raise ValueError("no candidate pair lies inside the recorded range")
    else:
        domain = np.ones(k, dtype=bool)
    rec_means, _ = surrogate.posterior(surrogate.pairs)
    delta = max(DELTA_FRACTION * float(np.max(rec_means) - np.median(rec_means)), float(min_delta))
    f = surrogate.sample(cands, n_samples=n_samples, seed=seed)  # [S, k]
    mean, sd = surrogate.posterior(cands)
    fmax = f.max(axis=1, keepdims=True)
    p_best = np.bincount(np.argmax(f, axis=1), minlength=k) / n_samples
    p_within = (f >= fmax - delta).mean(axis=0)
    order = [int(i) for i in np.argsort(-mean, kind="stable") if domain[i]]
    i_rec = order[0]
    episodes = surrogate.episodes_at(cands)
    near = _near_counts(surrogate, cands)
    thin = near < THIN_MIN_EPISODES
    runner_up: tuple[int, int] | None = None
    gap: Interval | None = None
    if len(order) > 1:
        i_run = order[1]
        runner_up = (int(cands[i_run, 0]), int(cands[i_run, 1]))
        gap = interval(f[:, i_rec] - f[:, i_run])
    rec = (int(cands[i_rec, 0]), int(cands[i_rec, 1]))
    confidence = float(p_within[i_rec])
    capped = surrogate.replicate_df < MIN_REPLICATE_DF and confidence > UNREPLICATED_CAP
    if capped:
        confidence = UNREPLICATED_CAP
    edge = _edge_notes(surrogate, rec)
    flat = int(np.sum(p_within >= 0.5)) >= FLAT_MIN_PAIRS
    flags: list[str] = []
    messages: list[str] = []
    if flat:
        flags.append("flat")
        messages.append(
            f"{int(np.sum(p_within >= 0.5))} pairs are about as good as the best: "
            "the choice among them matters little"
        )
    if edge:
        flags.append("edge")
        messages.append(
            "the best pair is at the edge of what was recorded: "
            + "; ".join(e.message for e in edge)
        )
    if capped:
        messages.append(
            f"too few repeated pairs to measure how much episodes vary: confidence is held at "
            f"{UNREPLICATED_CAP:.0%} until some pairs are recorded again"
        )
    if thin[i_rec]:
        flags.append("thin")
        messages.append(
            f"fewer than {THIN_MIN_EPISODES} episodes at or next to the best pair: "
            "record it (again) before relying on it"
        )
    pairs = [
        PairEstimate(
            biceps_threshold=int(cands[i, 0]),
            triceps_threshold=int(cands[i, 1]),
            mean=float(mean[i]),
            sd=float(sd[i]),
            p_best=float(p_best[i]),
            p_within_delta=float(p_within[i]),
            episodes=int(episodes[i]),
            episodes_near=int(near[i]),
            thin=bool(thin[i]),
            in_recorded_range=bool(domain[i]),
        )
        for i in range(k)
    ]
    return Assessment(
        recommended=rec,
        score=interval(f[:, i_rec]),
        confidence=confidence,
        confidence_capped=capped,
        p_best=float(p_best[i_rec]),
        delta=float(delta),
        runner_up=runner_up,
        gap=gap,
        pairs=pairs,
        flat=flat,
        edge=edge,
        thin=bool(thin[i_rec]),
        flags=flags,
        messages=messages,
        n_episodes=surrogate.n_episodes,
        noise_sd=surrogate.noise_sd,
        n_samples=int(n_samples),
        seed=int(seed),
    )


def _edge_notes(surrogate: PairSurrogate, rec: tuple[int, int]) -> list[EdgeNote]:
    notes = []
    for j, muscle in enumerate(("biceps", "triceps")):
        lo_rec = int(surrogate.pairs[:, j].min())
        hi_rec = int(surrogate.pairs[:, j].max())
        lo_b, hi_b = (surrogate.bounds.biceps, surrogate.bounds.triceps)[j]
        v = rec[j]
        for side, extreme, room in (
            ("below", lo_rec, lo_b < lo_rec),
            ("above", hi_rec, hi_rec < hi_b),
        ):
            if v != extreme:
                continue
            if room:
                msg = f"record {muscle} {side} {extreme}"
            else:
                bound = "lower" if side == "below" else "upper"
                msg = f"{muscle} {extreme} is already the {bound} bound"
            notes.append(EdgeNote(muscle, side, extreme, bool(room), msg))
    # an edge at the bounds leaves nothing to record: report only the ones that can be extended
    return [n for n in notes if n.can_extend]
