"""The MQF network (models/networks.py): VDN is the sum; QMIX is monotonic in every agent's Q;
replicates and agents are independent groups; forward and greedy agree with the basis."""

from __future__ import annotations

import numpy as np
import torch

from models import networks
from models.basis import Basis, max_exact
from models.config import MQFConfig
from models.networks import MQFNet, QMixer, VDNMixer


def test_vdn_total_is_sum():
    q = torch.randn(3, 2, 11)
    assert torch.equal(VDNMixer()(q, torch.zeros(3, 11, 3)), q[:, 0] + q[:, 1])


def test_qmix_monotonic_gradient_and_perturbation():
    g = torch.Generator().manual_seed(0)
    mix = QMixer(2, 3, 8, 16, g)
    s = torch.rand(2, 64, 3, generator=g)
    q = torch.randn(2, 2, 64, generator=g, requires_grad=True)
    tot = mix(q, s)
    (grad,) = torch.autograd.grad(tot.sum(), q)
    assert torch.all(grad >= 0)
    assert float(grad.abs().sum()) > 0
    for i in (0, 1):
        q2 = q.detach().clone()
        q2[:, i] += torch.rand(2, 64, generator=g) * 3
        assert torch.all(mix(q2, s) >= mix(q.detach(), s) - 1e-6)


def test_coefficient_nets_stack_groups_independently():
    g = torch.Generator().manual_seed(1)
    cfg = MQFConfig.from_overrides({"replicates": 3, "hidden_layers": 2, "hidden_width": 8})
    net = MQFNet(cfg, 3, g)
    s = torch.rand(3, 5, 3, generator=g)
    out = net.coefficients(s)
    assert out.shape == (3, 2, 5, cfg.n_basis)
    # group 2r+i equals running replicate r / agent i alone
    p = net.named_weights()
    r, i = 1, 1
    x = s[r]
    for layer in range(3):
        x = x @ p[f"coef.{layer}.W"][2 * r + i] + p[f"coef.{layer}.b"][2 * r + i]
        if layer < 2:
            x = torch.tanh(x)
    assert torch.allclose(out[r, i], x, atol=1e-6)


def test_parameter_names_are_the_stored_ones():
    """The module's names and shapes are the artifact's keys (no mapping on load)."""
    for mixer in ("vdn", "qmix"):
        cfg = MQFConfig.from_overrides({"mixer": mixer, "replicates": 2})
        net = MQFNet(cfg, 4, torch.Generator().manual_seed(0))
        shapes = {n: tuple(t.shape) for n, t in net.named_weights().items()}
        assert shapes == networks.expected_shapes(cfg, 4)
        loaded = MQFNet.load(cfg, 4, net.named_weights())
        s = torch.rand(2, 7, 4)
        a = torch.rand(2, 7, 2) * 2 - 1
        assert torch.equal(loaded(s, a), net(s, a))


def test_forward_is_the_mixed_basis_q_and_greedy_its_per_agent_argmax():
    cfg = MQFConfig.from_overrides({"mixer": "vdn", "replicates": 2, "hidden_width": 16})
    net = MQFNet(cfg, 3, torch.Generator().manual_seed(2))
    s = torch.rand(2, 9, 3, generator=torch.Generator().manual_seed(3))
    a = torch.rand(2, 9, 2, generator=torch.Generator().manual_seed(4)) * 2 - 1
    with torch.no_grad():
        coeffs = net.coefficients(s)
        phi = Basis(cfg.basis, cfg.order, cfg.coefficient_scaling).phi
        want = (coeffs[:, 0] * phi(a[..., 0])).sum(-1) + (coeffs[:, 1] * phi(a[..., 1])).sum(-1)
        assert torch.allclose(net(s, a), want, atol=1e-6)
        g = net.greedy(s)
        assert torch.equal(g, max_exact(coeffs, net.basis)[1].permute(0, 2, 1))
        assert torch.all(net.greedy_value(s) >= net(s, a) - 1e-6)


def test_qmix_grid_evaluation_matches_direct_mixing():
    """The chunked all-pairs QMIX evaluation equals mixing each (state, pair) directly."""
    from models.data import Scaling
    from models.q_readout import grid_values

    cfg = MQFConfig.from_overrides({"mixer": "qmix", "replicates": 2, "hidden_width": 16})
    g = torch.Generator().manual_seed(0)
    net = MQFNet(cfg, 3, g)
    sc = Scaling(135.0, 100.0, (20.0, 50.0), (20.0, 40.0))
    states = torch.rand(70, 3, generator=g)
    gb, gt = np.array([20.0, 33.0, 50.0]), np.array([20.0, 40.0])
    with torch.no_grad():
        v = grid_values(net, states, sc, gb, gt)
        for i, b in enumerate(gb):
            for j, t in enumerate(gt):
                a = torch.from_numpy(sc.scale_actions(np.full(70, b), np.full(70, t)))
                q = net(states[None].expand(2, 70, 3), a[None].expand(2, 70, 2))
                assert np.allclose(v[:, i, j], q.mean(-1).double().numpy(), atol=1e-5)
