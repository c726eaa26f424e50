"""What the patient felt, on the pair surface: comparisons of two pairs as observations of
the difference of their values (ADR 0026).

A comparison says the pair ``better`` felt better than ``worse`` (or, ``same``, that the
two felt about the same). On the pair surrogate's latent value ``f`` (the GP of
``models.surrogate``, standardised units) it is an observation of the difference
``d = f(better) - f(worse)``:

* a strict preference has the probit likelihood ``P(better felt better | d) = Phi(d / s)``
  (Thurstone / Bradley-Terry-like: the larger the true difference, the surer the patient);
* "about the same" is a Gaussian observation ``0 = d + e``, ``e ~ N(0, s^2)``.

The probit sites are replaced by Gaussian ones by expectation propagation (``EP_SWEEPS``
sweeps; each site's cavity is the posterior given every other observation, exactly), so
the posterior stays one Gaussian process conditioned on linear observations: the
episodes' pooled means at the GP's inputs and one difference per comparison. Every
screen reads its means, intervals and joint samples as before, and the proposals'
acquisition runs on it (``LinearObservationGP``, a BoTorch ``Model``). The surface's
hyperparameters stay those fitted to the episodes (a few comparisons say little about a
lengthscale).

``s`` is ``PREFERENCE_SD`` in the episodes' score standard deviation: how much two pairs'
values must differ for the patient to tell them apart about 84% of the time (chosen on
the training population, docs/benchmarks.md "Preferences").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

DTYPE = torch.float64
PREFERENCE_SD = 0.25  # probit scale s, in the episodes' score sd (see the module doc)
EP_SWEEPS = 4
JITTER = 1e-8


@dataclass(frozen=True)
class Comparisons:
    """``better [k, 2]``, ``worse [k, 2]`` pairs (biceps, triceps) and ``same [k]``."""

    better: np.ndarray
    worse: np.ndarray
    same: np.ndarray

    @classmethod
    def of(cls, items: Any) -> Comparisons:
        """From ``(better, worse, same)`` triples (or objects with those attributes)."""
        rows = [
            (tuple(i.better), tuple(i.worse), bool(i.same))
            if hasattr(i, "better")
            else (tuple(i[0]), tuple(i[1]), bool(i[2]))
            for i in items
        ]
        better = np.array([r[0] for r in rows], dtype=float).reshape(-1, 2)
        worse = np.array([r[1] for r in rows], dtype=float).reshape(-1, 2)
        same = np.array([r[2] for r in rows], dtype=bool)
        if not (np.all(np.isfinite(better)) and np.all(np.isfinite(worse))):
            raise ValueError("comparisons contain a non-finite threshold")
        if np.any(np.all(better == worse, axis=1)):
            raise ValueError("a comparison compares a pair with itself")
        return cls(better=better, worse=worse, same=same)

    def __len__(self) -> int:
        return len(self.same)

    def points(self) -> np.ndarray:
        """Every compared pair: ``[2k, 2]``, each comparison's better then worse."""
        return np.stack([self.better, self.worse], axis=1).reshape(-1, 2)


@dataclass
class LinearObservations:
    """A GP conditioned on linear observations ``y = A f(Z) + e``, ``e ~ N(0, diag(noise))``.

    Standardised units; the constant prior mean ``mean`` and ``kernel`` (GPyTorch) are the
    surrogate's. ``points`` are normalised inputs.
    """

    points: torch.Tensor  # Z [p, 2]
    a: torch.Tensor  # [o, p]
    y: torch.Tensor  # [o]
    noise: torch.Tensor  # [o]
    mean: float
    kernel: Any
    _chol: torch.Tensor | None = None
    _alpha: torch.Tensor | None = None

    def _solve(self) -> tuple[torch.Tensor, torch.Tensor]:
        if self._chol is None or self._alpha is None:
            with torch.no_grad():
                kzz = self.kernel(self.points).to_dense()
                c = self.a @ kzz @ self.a.T + torch.diag(self.noise)
                c = c + JITTER * torch.eye(len(c), dtype=DTYPE)
                self._chol = torch.linalg.cholesky(c)
                resid = (self.y - self.a.sum(dim=1) * self.mean)[:, None]
                self._alpha = torch.cholesky_solve(resid, self._chol)[:, 0]
        return self._chol, self._alpha

    def joint(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean ``[..., q]`` and covariance ``[..., q, q]`` of ``f`` at ``x [..., q, 2]``."""
        chol, alpha = self._solve()
        cross = self.kernel(x, self.points).to_dense() @ self.a.T  # [..., q, o]
        mean = self.mean + cross @ alpha
        v = torch.linalg.solve_triangular(chol, cross.transpose(-1, -2), upper=False)
        cov = self.kernel(x).to_dense() - v.transpose(-1, -2) @ v
        return mean, cov

    def marginal(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and variance ``[q]`` of ``f`` at ``x [q, 2]`` (no q x q covariance)."""
        chol, alpha = self._solve()
        cross = self.kernel(x, self.points).to_dense() @ self.a.T
        mean = self.mean + cross @ alpha
        v = torch.linalg.solve_triangular(chol, cross.T, upper=False)
        prior = self.kernel(x, diag=True)
        return mean, prior - (v * v).sum(dim=0)


def _difference_rows(n_inputs: int, k: int) -> torch.Tensor:
    """``[k, n_inputs + 2k]``: row j is ``f(better_j) - f(worse_j)``."""
    rows = torch.zeros(k, n_inputs + 2 * k, dtype=DTYPE)
    for j in range(k):
        rows[j, n_inputs + 2 * j] = 1.0
        rows[j, n_inputs + 2 * j + 1] = -1.0
    return rows


def condition(
    kernel: Any,
    mean: float,
    inputs: torch.Tensor,
    input_means: torch.Tensor,
    input_noise: torch.Tensor,
    comparisons: Comparisons,
    compared: torch.Tensor,
    scale: float | None = None,
) -> LinearObservations:
    """The surrogate's GP (pooled episode means ``input_means`` at ``inputs`` with noise
    ``input_noise``, standardised) conditioned on ``comparisons`` too (``compared``: their
    pairs, normalised, as ``Comparisons.points`` orders them), by EP (see the module doc)."""
    kernel.requires_grad_(False)  # fixed hyperparameters: no gradient through them
    g, k = len(inputs), len(comparisons)
    points = torch.cat([inputs, compared], dim=0)
    a = torch.cat([torch.eye(g, g + 2 * k, dtype=DTYPE), _difference_rows(g, k)], dim=0)
    s2 = float(PREFERENCE_SD if scale is None else scale) ** 2
    same = torch.as_tensor(comparisons.same)
    site_y = torch.zeros(k, dtype=DTYPE)
    # a "same" site is Gaussian already; a strict one starts uninformative (infinite variance)
    site_var = torch.where(same, torch.tensor(s2, dtype=DTYPE), torch.tensor(math.inf))
    with torch.no_grad():
        kzz = kernel(points).to_dense()
    strict = [j for j in range(k) if not bool(same[j])]
    for _ in range(EP_SWEEPS if strict else 0):
        for j in strict:
            keep = [i for i in range(k) if i != j and math.isfinite(float(site_var[i]))]
            rows = torch.cat([a[:g], a[g + torch.as_tensor(keep, dtype=torch.long)]], dim=0)
            y = torch.cat([input_means, site_y[keep]])
            noise = torch.cat([input_noise, site_var[keep]])
            m, v = _cavity(kzz, mean, rows, y, noise, a[g + j])
            site_y[j], site_var[j] = _probit_site(m, v, s2)
    return LinearObservations(
        points=points,
        a=a,
        y=torch.cat([input_means, site_y]),
        noise=torch.cat([input_noise, site_var]),
        mean=float(mean),
        kernel=kernel,
    )


def _cavity(
    kzz: torch.Tensor,
    mean: float,
    rows: torch.Tensor,
    y: torch.Tensor,
    noise: torch.Tensor,
    w: torch.Tensor,
) -> tuple[float, float]:
    """Mean and variance of ``w . f(Z)`` given the observations ``rows``, ``y``, ``noise``."""
    c = rows @ kzz @ rows.T + torch.diag(noise) + JITTER * torch.eye(len(rows), dtype=DTYPE)
    chol = torch.linalg.cholesky(c)
    cross = (w @ kzz @ rows.T)[:, None]
    resid = (y - rows.sum(dim=1) * mean)[:, None]
    m = float(w.sum()) * mean + float((cross.T @ torch.cholesky_solve(resid, chol))[0, 0])
    v = float(w @ kzz @ w) - float((cross.T @ torch.cholesky_solve(cross, chol))[0, 0])
    return m, max(v, 1e-12)


def _probit_site(m: float, v: float, s2: float) -> tuple[float, float]:
    """The Gaussian site (mean, variance) whose product with the cavity ``N(m, v)`` has the
    moments of ``N(m, v) * Phi(d / s)`` (the tilted distribution)."""
    denom = math.sqrt(s2 + v)
    z = m / denom
    zt = torch.tensor(z, dtype=DTYPE)
    ratio = float(
        torch.exp(-0.5 * zt * zt - 0.5 * math.log(2 * math.pi) - torch.special.log_ndtr(zt))
    )
    mean_t = m + v * ratio / denom
    var_t = v - v * v * ratio * (z + ratio) / (s2 + v)
    var_t = min(max(var_t, 1e-12), v * (1 - 1e-9))
    site_var = 1.0 / (1.0 / var_t - 1.0 / v)
    site_mean = site_var * (mean_t / var_t - m / v)
    return site_mean, site_var


def model(obs: LinearObservations) -> Any:
    """``obs`` as a BoTorch ``Model`` (what the proposals' acquisition evaluates)."""
    from botorch.models.model import Model
    from botorch.posteriors.gpytorch import GPyTorchPosterior
    from gpytorch.distributions import MultivariateNormal

    class LinearObservationGP(Model):
        """The pair surface conditioned on episodes and comparisons (latent values)."""

        _supports_cache_root = False

        @property
        def num_outputs(self) -> int:
            return 1

        @property
        def batch_shape(self) -> torch.Size:
            return torch.Size([])

        def posterior(  # type: ignore[override]
            self,
            X: torch.Tensor,  # noqa: N803 (BoTorch's name)
            output_indices: Any = None,
            observation_noise: Any = False,
            posterior_transform: Any = None,
            **kwargs: Any,
        ) -> Any:
            mean, cov = obs.joint(X)
            q = cov.shape[-1]
            cov = cov + JITTER * torch.eye(q, dtype=DTYPE)
            post = GPyTorchPosterior(MultivariateNormal(mean, cov))
            return post if posterior_transform is None else posterior_transform(post)

    return LinearObservationGP()


#: recorded pairs, best posterior mean first, among which a comparison is sought
COMPARE_AMONG = 6
#: a comparison is asked for only while the order of its two pairs is this uncertain
COMPARE_UNSURE = (0.1, 0.9)


@dataclass(frozen=True)
class Question:
    """The comparison to ask: which of ``a`` and ``b`` felt better."""

    a: tuple[int, int]
    b: tuple[int, int]
    p_b_better: float  # posterior probability that b's value exceeds a's
    eubo: float  # expected utility of the best of the two (score units)


def question(
    samples: np.ndarray,
    pairs: np.ndarray,
    asked: set[frozenset[tuple[float, float]]] | None = None,
) -> Question | None:
    """The most informative comparison among recorded ``pairs [m, 2]``, from their joint
    posterior ``samples [S, m]`` (score units), or None when no two pairs' order is unsure.

    EUBO (Lin et al. 2022, "Preference exploration for efficient Bayesian optimization
    with multiple outcomes"): of the ``COMPARE_AMONG`` recorded pairs of highest mean, the
    two whose better one is expected to be best, ``E[max(f(a), f(b))]``, among those whose
    order is unsure (``COMPARE_UNSURE``) and not compared before (``asked``) when another
    is left. ``a`` is the one of higher mean.
    """
    m = len(pairs)
    if m < 2:
        return None
    order = np.argsort(-samples.mean(axis=0), kind="stable")[:COMPARE_AMONG]
    asked = asked or set()
    best: tuple[bool, float, int, int, float] | None = None
    for x, i in enumerate(order):
        for j in order[x + 1 :]:
            p = float((samples[:, j] > samples[:, i]).mean())
            if not COMPARE_UNSURE[0] < p < COMPARE_UNSURE[1]:
                continue
            key = frozenset({tuple(map(float, pairs[i])), tuple(map(float, pairs[j]))})
            eubo = float(np.maximum(samples[:, i], samples[:, j]).mean())
            cand = (key not in asked, eubo, int(i), int(j), p)
            if best is None or cand[:2] > best[:2]:
                best = cand
    if best is None:
        return None
    _, eubo, i, j, p = best
    return Question(
        a=(int(pairs[i, 0]), int(pairs[i, 1])),
        b=(int(pairs[j, 0]), int(pairs[j, 1])),
        p_b_better=p,
        eubo=eubo,
    )
