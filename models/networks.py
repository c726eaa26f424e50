"""The Mixed Q-Functional as one ``torch.nn.Module``: coefficient networks, basis and mixer,
stacked over replicates and agents.

``MQFNet`` holds R replicates x 2 agents as a batched ensemble: every layer's weights
are one tensor with a leading *group* dimension (``BatchedLinear``: ``x [G, B, in] @ W
[G, in, out] + b`` by ``torch.baddbmm``), so the replicates train together with one
optimizer and one backward pass.  Group ``g = 2 r + i`` is agent ``i`` (0 biceps, 1
triceps) of replicate ``r``.  Because every replicate's loss depends only on its own
weights and Adam is elementwise, the stacked training is mathematically R independent
trainings.

    Q_i(s, a_i) = C_i(s)^T Phi(a_i)          ``coefficients``, ``agent_q`` (the basis: models.basis)
    Q_total     = mix(s, Q_1, Q_2)            VDN (sum) or QMIX (monotonic), ``mix``
    net(s, a)   -> Q_total [R, B]             ``forward``
    net.greedy(s) -> argmax_a Q_i(s, a) [R, B, 2]   per agent (the mixers are monotonic)

Initialisation matches ``torch.nn.Linear`` (uniform in +-1/sqrt(fan_in) for weights and
biases), drawn from an explicit ``torch.Generator`` in a fixed order (coefficient layers,
then the QMIX hypernetworks).

The parameter names are the safetensors keys of a stored model (``state_dict()``):

* ``coef.{l}.W`` ``[G, in, out]``, ``coef.{l}.b`` ``[G, 1, out]`` - coefficient MLP layers,
  the last one outputs the K basis coefficients.
* QMIX only, stacked over R: ``mix.{w1a,w1b,b1,w2a,w2b,va,vb}.{W,b}``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import nn

from models.basis import Basis, greedy_action, max_exact

if TYPE_CHECKING:
    from models.config import MQFConfig

Params = dict[str, torch.Tensor]
N_AGENTS = 2


def _uniform(shape: tuple[int, ...], bound: float, gen: torch.Generator) -> torch.Tensor:
    return (torch.rand(shape, generator=gen) * 2.0 - 1.0) * bound


class BatchedLinear(nn.Module):
    """``groups`` independent linear layers as one batched product."""

    def __init__(
        self, groups: int, fan_in: int, fan_out: int, gen: torch.Generator | None = None
    ) -> None:
        super().__init__()
        if gen is None:  # to be loaded
            w, b = torch.empty(groups, fan_in, fan_out), torch.empty(groups, 1, fan_out)
        else:
            bound = 1.0 / math.sqrt(fan_in)
            w = _uniform((groups, fan_in, fan_out), bound, gen)
            b = _uniform((groups, 1, fan_out), bound, gen)
        self.W = nn.Parameter(w)
        self.b = nn.Parameter(b)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x [G, B, in] @ W [G, in, out] + b``."""
        return torch.baddbmm(self.b, x, self.W)


class QMixer(nn.Module):
    """QMIX hypernetworks (Rashid et al. 2018): mixing weights are functions of the state."""

    def __init__(
        self, replicates: int, state_dim: int, embed: int, hyper: int,
        gen: torch.Generator | None = None,
    ) -> None:  # fmt: skip
        super().__init__()
        r = replicates
        self.w1a = BatchedLinear(r, state_dim, hyper, gen)
        self.w1b = BatchedLinear(r, hyper, N_AGENTS * embed, gen)
        self.b1 = BatchedLinear(r, state_dim, embed, gen)
        self.w2a = BatchedLinear(r, state_dim, hyper, gen)
        self.w2b = BatchedLinear(r, hyper, embed, gen)
        self.va = BatchedLinear(r, state_dim, embed, gen)
        self.vb = BatchedLinear(r, embed, 1, gen)

    def weights(self, states: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """For states ``[R, B, S]``: |W1| [R, B, 2, E], b1 [R, B, E], |W2| [R, B, E], V [R, B]."""
        r, b, _ = states.shape
        w1 = self.w1b(torch.relu(self.w1a(states))).abs().reshape(r, b, N_AGENTS, -1)
        b1 = self.b1(states)
        w2 = self.w2b(torch.relu(self.w2a(states))).abs()
        v = self.vb(torch.relu(self.va(states)))[..., 0]
        return w1, b1, w2, v

    def forward(self, agent_q: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        """``Q_total = elu(q^T |W1(s)| + b1(s)) |W2(s)| + V(s)``.

        ``|.|`` makes every mixing weight non-negative, so ``dQ_total/dQ_i >= 0``:
        the total is monotonic in each agent's Q and the joint argmax is the
        per-agent argmax.  ``agent_q [R, 2, B]``, ``states [R, B, S]`` -> ``[R, B]``.
        """
        w1, b1, w2, v = self.weights(states)
        q = agent_q.permute(0, 2, 1)  # [R, B, 2]
        hidden = F.elu(torch.einsum("rba,rbae->rbe", q, w1) + b1)
        return (hidden * w2).sum(-1) + v


class VDNMixer(nn.Module):
    """VDN: ``Q_total = sum_i Q_i``; ``agent_q [R, 2, B] -> [R, B]`` (no weights)."""

    def forward(self, agent_q: torch.Tensor, states: torch.Tensor) -> torch.Tensor:  # noqa: ARG002
        return agent_q.sum(dim=1)


class MQFNet(nn.Module):
    """R replicates of the two-agent Q-functional: coefficient networks, basis, mixer."""

    def __init__(
        self, config: MQFConfig, state_dim: int, gen: torch.Generator | None = None
    ) -> None:
        super().__init__()
        self.replicates = config.replicates
        self.activation = config.activation
        self.basis = Basis(config.basis, config.order, config.coefficient_scaling)
        sizes = [state_dim] + [config.hidden_width] * config.hidden_layers + [config.n_basis]
        groups = N_AGENTS * config.replicates
        self.coef = nn.ModuleList(
            BatchedLinear(groups, fi, fo, gen) for fi, fo in zip(sizes[:-1], sizes[1:], strict=True)
        )
        self.mix: nn.Module = (
            QMixer(
                config.replicates, state_dim, config.qmix_embed_dim, config.qmix_hyper_width, gen
            )
            if config.mixer == "qmix"
            else VDNMixer()
        )

    @classmethod
    def load(cls, config: MQFConfig, state_dim: int, tensors: Params) -> MQFNet:
        """The network of a stored model: ``tensors`` checked against the config, then copied."""
        check_shapes(config, state_dim, tensors)
        net = cls(config, state_dim)
        net.load_state_dict(tensors)
        return net.requires_grad_(False)

    def coefficients(self, states: torch.Tensor) -> torch.Tensor:
        """C_i(s) for every replicate and agent: ``states [R, B, S]`` (each replicate may see
        its own batch; both agents of a replicate see the same one) -> ``[R, 2, B, K]``."""
        r, b, s = states.shape
        x = states[:, None].expand(r, N_AGENTS, b, s).reshape(r * N_AGENTS, b, s)
        act = torch.tanh if self.activation == "tanh" else torch.relu
        last = len(self.coef) - 1
        for layer, lin in enumerate(self.coef):
            x = lin(x)
            if layer < last:
                x = act(x)
        return x.reshape(r, N_AGENTS, b, -1)

    def agent_q(self, coeffs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_i(s, a_i): ``coeffs [R, 2, B, K]``, ``actions [R, B, 2]`` -> ``[R, 2, B]``."""
        phi = self.basis.phi(actions.permute(0, 2, 1))  # [R, 2, B, K]
        return (coeffs * phi).sum(-1)

    def evaluate(
        self, states: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(Q_total [R, B], agent Q [R, 2, B], coefficients [R, 2, B, K]) for states
        ``[R, B, S]`` and actions ``[R, B, 2]`` (scaled to [-1, 1])."""
        coeffs = self.coefficients(states)
        q = self.agent_q(coeffs, actions)
        return self.mix(q, states), q, coeffs

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_total(s, a) ``[R, B]`` for states ``[R, B, S]`` and actions ``[R, B, 2]``."""
        return self.evaluate(states, actions)[0]

    def greedy(self, states: torch.Tensor, coeffs: torch.Tensor | None = None) -> torch.Tensor:
        """argmax_a Q_i(s, a) on [-1, 1] per agent (exact where the basis allows):
        ``[R, B, 2]``; ``coeffs``: the states' coefficients when already computed."""
        c = self.coefficients(states) if coeffs is None else coeffs
        return greedy_action(c, self.basis).permute(0, 2, 1)

    def greedy_value(
        self, states: torch.Tensor, coeffs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``max_a Q_total(s, a)`` at the greedy action ``[R, B]``."""
        c = self.coefficients(states) if coeffs is None else coeffs
        return self.mix(self.agent_q(c, self.greedy(states, c)), states)

    def next_max(
        self,
        states: torch.Tensor,
        method: str,
        *,
        samples: torch.Tensor | None = None,
        support: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``max_a' Q_total(s', a')`` ``[R, B]`` by ``method`` (the per-agent max, mixed):
        sampled (one product with ``Phi(samples)``), exact (endpoints and critical points)
        or in_support (over each agent's recorded thresholds)."""
        coeffs = self.coefficients(states)
        basis = self.basis
        if method == "sampled":
            assert samples is not None
            m = (coeffs @ basis.phi(samples).T).amax(dim=-1)  # amax: no argmax indices needed
        elif method == "exact":
            m = max_exact(coeffs, basis)[0]
        elif method == "in_support":
            assert support is not None
            m = torch.stack(
                [(coeffs[:, i] @ basis.phi(support[i]).T).amax(-1) for i in (0, 1)], dim=1
            )
        else:
            raise ValueError(f"unknown max method {method!r}")
        return self.mix(m, states)

    def named_weights(self) -> Params:
        """The weights by their stored names, detached."""
        return {n: p.detach() for n, p in self.named_parameters()}


def expected_shapes(config: Any, state_dim: int) -> dict[str, tuple[int, ...]]:
    """Names and shapes of the parameters a config implies (used to validate loaded weights)."""
    r, g = config.replicates, N_AGENTS * config.replicates
    out: dict[str, tuple[int, ...]] = {}
    sizes = [state_dim] + [config.hidden_width] * config.hidden_layers + [config.n_basis]
    for layer, (fi, fo) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        out[f"coef.{layer}.W"], out[f"coef.{layer}.b"] = (g, fi, fo), (g, 1, fo)
    if config.mixer == "qmix":
        e, h = config.qmix_embed_dim, config.qmix_hyper_width
        for name, fi, fo in (
            ("w1a", state_dim, h),
            ("w1b", h, N_AGENTS * e),
            ("b1", state_dim, e),
            ("w2a", state_dim, h),
            ("w2b", h, e),
            ("va", state_dim, e),
            ("vb", e, 1),
        ):
            out[f"mix.{name}.W"], out[f"mix.{name}.b"] = (r, fi, fo), (r, 1, fo)
    return out


def check_shapes(config: Any, state_dim: int, tensors: Params) -> None:
    """Raise ValueError unless ``tensors`` has exactly the float32 parameters the config implies."""
    exp = expected_shapes(config, state_dim)
    if set(exp) != set(tensors):
        raise ValueError(
            f"weights do not match the config: expected {sorted(exp)}, got {sorted(tensors)}"
        )
    for name, shape in exp.items():
        t = tensors[name]
        if tuple(t.shape) != shape or t.dtype != torch.float32:
            raise ValueError(
                f"weight {name}: expected float32 {shape}, got {t.dtype} {tuple(t.shape)}"
            )
