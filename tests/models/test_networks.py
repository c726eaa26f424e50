"""Mixers: VDN is the sum; QMIX is monotonic in every agent's Q."""

from __future__ import annotations

import torch

from models import networks


def test_vdn_total_is_sum():
    q = torch.randn(3, 2, 11)
    assert torch.equal(networks.mix_vdn(q), q[:, 0] + q[:, 1])
    assert torch.allclose(networks.mix("vdn", {}, q, torch.zeros(3, 11, 3)), q.sum(1))


def test_qmix_monotonic_gradient_and_perturbation():
    g = torch.Generator().manual_seed(0)
    p = networks.init_qmix(2, 3, 8, 16, g)
    s = torch.rand(2, 64, 3, generator=g)
    q = torch.randn(2, 2, 64, generator=g, requires_grad=True)
    tot = networks.mix_qmix(p, q, s)
    (grad,) = torch.autograd.grad(tot.sum(), q)
    assert torch.all(grad >= 0)
    assert float(grad.abs().sum()) > 0
    for i in (0, 1):
        q2 = q.detach().clone()
        q2[:, i] += torch.rand(2, 64, generator=g) * 3
        assert torch.all(networks.mix_qmix(p, q2, s) >= networks.mix_qmix(p, q.detach(), s) - 1e-6)


def test_coefficient_nets_stack_groups_independently():
    g = torch.Generator().manual_seed(1)
    p = networks.init_coefficient_nets(3, 3, 3, 2, 8, g)
    s = torch.rand(3, 5, 3, generator=g)
    out = networks.coefficients(p, s)
    assert out.shape == (3, 2, 5, 3)
    # group 2r+i equals running replicate r / agent i alone
    r, i = 1, 1
    x = s[r]
    for layer in range(3):
        x = x @ p[f"coef.{layer}.W"][2 * r + i] + p[f"coef.{layer}.b"][2 * r + i]
        if layer < 2:
            x = torch.tanh(x)
    assert torch.allclose(out[r, i], x, atol=1e-6)


def test_qmix_grid_evaluation_matches_direct_mixing():
    """The chunked all-pairs QMIX evaluation equals mixing each (state, pair) directly."""
    import numpy as np

    from models.basis import Basis
    from models.config import MQFConfig
    from models.data import Scaling
    from models.mqf import init_params, q_total_of
    from models.recommend import grid_values

    cfg = MQFConfig.from_overrides({"mixer": "qmix", "replicates": 2, "hidden_width": 16})
    g = torch.Generator().manual_seed(0)
    p = init_params(cfg, 3, g)
    sc = Scaling(135.0, 100.0, (20.0, 50.0), (20.0, 40.0))
    states = torch.rand(70, 3, generator=g)
    gb, gt = np.array([20.0, 33.0, 50.0]), np.array([20.0, 40.0])
    v = grid_values(cfg, Basis(), p, states, sc, gb, gt)
    for i, b in enumerate(gb):
        for j, t in enumerate(gt):
            a = torch.from_numpy(sc.scale_actions(np.full(70, b), np.full(70, t)))
            q = q_total_of(
                cfg, Basis(), p, states[None].expand(2, 70, 3), a[None].expand(2, 70, 2)
            )[0]
            assert np.allclose(v[:, i, j], q.mean(-1).double().numpy(), atol=1e-5)
