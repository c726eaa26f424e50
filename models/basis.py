"""Basis functions over one action dimension (D = 1) and maxima of Q-functionals.

``Q_i(s, a) = C_i(s)^T Phi(a)`` with ``Phi(a) = w * phi(a)`` where ``phi`` is

* polynomial, order O:  ``[1, a, a^2, ..., a^O]``                  (K = O + 1)
* Legendre, order O:    ``[P_0(a), P_1(a), ..., P_O(a)]``           (K = O + 1)
* Fourier, order O:     ``[1, cos(pi a), sin(pi a), ..., cos(O pi a), sin(O pi a)]``  (K = 2O + 1)

and ``w`` is the public code's coefficient scaling: each coefficient is
divided by the squared norm of its exponent (polynomial, Legendre: the degree
j) or frequency (Fourier: j) vector, 1 for the constant term.  For D = 1 the
squared norm is ``j^2``.  ``coefficient_scaling=False`` sets ``w = 1``.
In general ``K = C(O + D, D)`` for polynomial/Legendre; D = 1 here.

Maxima over ``a in [-1, 1]`` (all batched, one matrix product per call):

* :func:`max_sampled` - N uniformly drawn actions (paper).
* :func:`max_exact` - polynomial/Legendre only: the maximum is at an endpoint
  or at a real root of dQ/da; for O = 2 that root is the vertex, for O >= 3
  the roots are the eigenvalues of the derivative's companion matrix (real
  parts, clamped to [-1, 1]: every candidate is a feasible action, and the
  true maximiser is among them).
* :func:`max_over` - over a given finite action set (the thresholds present
  in the data: the conservative, in-support choice).
"""

from __future__ import annotations

import math

import torch


def n_basis(basis: str, order: int, action_dim: int = 1) -> int:
    """K: C(O + D, D) for polynomial/Legendre; 2O + 1 for Fourier (D = 1)."""
    if basis in ("polynomial", "legendre"):
        return math.comb(order + action_dim, action_dim)
    if basis == "fourier":
        if action_dim != 1:
            raise ValueError("Fourier basis implemented for D = 1 only")
        return 2 * order + 1
    raise ValueError(f"unknown basis {basis!r}")


def exponents(basis: str, order: int) -> list[int]:
    """Degree (frequency) of each basis function, in output order."""
    if basis == "fourier":
        return [0] + [j for j in range(1, order + 1) for _ in (0, 1)]
    return list(range(order + 1))


def coefficient_weights(basis: str, order: int, scaling: bool = True) -> torch.Tensor:
    """w_j = 1 / ||e_j||^2 (1 for the constant), or all ones when scaling is off."""
    e = exponents(basis, order)
    if not scaling:
        return torch.ones(len(e))
    return torch.tensor([1.0 if j == 0 else 1.0 / float(j * j) for j in e])


def raw_basis(basis: str, order: int, a: torch.Tensor) -> torch.Tensor:
    """phi(a) without the coefficient scaling: ``[..., K]``."""
    if basis == "polynomial":
        return (
            torch.stack([a**j for j in range(order + 1)], dim=-1)
            if order
            else torch.ones_like(a)[..., None]
        )
    if basis == "legendre":
        ps = [torch.ones_like(a), a]
        for n in range(1, order):
            # Bonnet: (n+1) P_{n+1} = (2n+1) a P_n - n P_{n-1}
            ps.append(((2 * n + 1) * a * ps[n] - n * ps[n - 1]) / (n + 1))
        return torch.stack(ps[: order + 1], dim=-1)
    if basis == "fourier":
        cols = [torch.ones_like(a)]
        for j in range(1, order + 1):
            cols += [torch.cos(j * math.pi * a), torch.sin(j * math.pi * a)]
        return torch.stack(cols, dim=-1)
    raise ValueError(f"unknown basis {basis!r}")


class Basis:
    """A basis family with its scaling; ``phi(a)`` returns ``w * phi_raw(a)``."""

    def __init__(self, basis: str = "polynomial", order: int = 2, scaling: bool = True) -> None:
        self.name, self.order, self.scaling = basis, order, scaling
        self.k = n_basis(basis, order)
        self.weights = coefficient_weights(basis, order, scaling)

    def phi(self, a: torch.Tensor) -> torch.Tensor:
        return raw_basis(self.name, self.order, a) * self.weights.to(a.dtype)

    @property
    def supports_exact(self) -> bool:
        return self.name in ("polynomial", "legendre")

    def power_matrix(self) -> torch.Tensor:
        """M with ``phi(a) = M @ [1, a, ..., a^O]`` (scaling included); polynomial/Legendre only."""
        o = self.order
        if self.name == "polynomial":
            m = torch.eye(o + 1, dtype=torch.float64)
        elif self.name == "legendre":
            rows = [[1.0] + [0.0] * o, [0.0, 1.0] + [0.0] * (o - 1)]
            for n in range(1, o):
                nxt = [0.0] * (o + 1)
                for d in range(o + 1):
                    if d >= 1:
                        nxt[d] += (2 * n + 1) * rows[n][d - 1] / (n + 1)
                    nxt[d] -= n * rows[n - 1][d] / (n + 1)
                rows.append(nxt)
            m = torch.tensor(rows[: o + 1], dtype=torch.float64)
        else:
            raise ValueError("power form exists for polynomial and Legendre bases only")
        return (m * self.weights.double()[:, None]).float()


def q_values(coeffs: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
    """Q for every (row, action): ``coeffs [..., B, K] @ phi[A, K].T -> [..., B, A]`` in one product."""
    return coeffs @ phi.T


def max_sampled(
    coeffs: torch.Tensor, basis: Basis, actions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Max over the given uniformly drawn actions ``[N]``: (values [..., B], argmax actions [..., B])."""
    q = q_values(coeffs, basis.phi(actions))
    v, i = q.max(dim=-1)
    return v, actions[i]


def max_over(
    coeffs: torch.Tensor, basis: Basis, actions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Max over a finite action set (e.g. the thresholds present in the data)."""
    return max_sampled(coeffs, basis, actions)


def exact_candidates(coeffs: torch.Tensor, basis: Basis) -> torch.Tensor:
    """Endpoints and real critical points in [-1, 1]: ``[..., B, C]``."""
    o = basis.order
    p = coeffs @ basis.power_matrix().to(coeffs.dtype)  # power-form coefficients [..., B, O+1]
    ends = torch.tensor([-1.0, 1.0], dtype=coeffs.dtype).expand(*p.shape[:-1], 2)
    if o <= 1:
        return ends
    if o == 2:
        # dQ/da = p1 + 2 p2 a = 0 -> a = -p1 / (2 p2); p2 == 0 gives +-inf/nan, replaced by an endpoint.
        x = -p[..., 1] / (2.0 * p[..., 2])
        x = torch.nan_to_num(x, nan=-1.0, posinf=1.0, neginf=-1.0).clamp(-1.0, 1.0)
        return torch.cat([ends, x[..., None]], dim=-1)
    # dQ/da has degree O-1 with coefficients d_j = (j+1) p_{j+1}; roots = eigenvalues of its companion matrix.
    d = p[..., 1:] * torch.arange(1, o + 1, dtype=p.dtype)
    lead = d[..., -1:]
    lead = torch.where(lead.abs() < 1e-12, torch.full_like(lead, 1e-12), lead)
    monic = d[..., :-1] / lead  # [..., B, O-1]
    n = o - 1
    comp = torch.zeros(*monic.shape[:-1], n, n, dtype=torch.float64)
    if n > 1:
        comp[..., 1:, :-1] = torch.eye(n - 1, dtype=torch.float64)
    comp[..., :, -1] = -monic.double()
    roots = torch.linalg.eigvals(comp).real.to(coeffs.dtype)
    roots = torch.nan_to_num(roots, nan=-1.0, posinf=1.0, neginf=-1.0).clamp(-1.0, 1.0)
    return torch.cat([ends, roots], dim=-1)


def max_exact(coeffs: torch.Tensor, basis: Basis) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact max of ``C^T Phi(a)`` on [-1, 1]: (values [..., B], argmax actions [..., B])."""
    if not basis.supports_exact:
        raise ValueError(f"exact maximum needs a polynomial or Legendre basis, not {basis.name}")
    with torch.no_grad():
        cand = exact_candidates(coeffs.detach(), basis)  # candidates carry no gradient
    q = (coeffs[..., None, :] * basis.phi(cand)).sum(-1)  # [..., B, C]
    v, i = q.max(dim=-1)
    return v, cand.gather(-1, i[..., None]).squeeze(-1)


def argmax_dense(coeffs: torch.Tensor, basis: Basis, n: int = 2001) -> torch.Tensor:
    """Argmax on a dense grid of [-1, 1] (for bases without an exact max)."""
    grid = torch.linspace(-1.0, 1.0, n, dtype=coeffs.dtype)
    return max_over(coeffs, basis, grid)[1]


def greedy_action(coeffs: torch.Tensor, basis: Basis) -> torch.Tensor:
    """argmax_a Q(s, a) on [-1, 1], exact where possible."""
    return max_exact(coeffs, basis)[1] if basis.supports_exact else argmax_dense(coeffs, basis)
