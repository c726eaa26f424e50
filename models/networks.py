"""Coefficient networks and mixers, stacked over replicates and agents.

All weights live in plain tensors with a leading *group* dimension so that R
replicates x 2 agents train together with batched matrix products
(``torch.baddbmm``), one optimizer and one backward pass.  Group ``g = 2 r +
i`` is agent ``i`` (0 biceps, 1 triceps) of replicate ``r``.  Because every
replicate's loss depends only on its own weights and Adam is elementwise, the
stacked training is mathematically R independent trainings.

Initialisation matches ``torch.nn.Linear`` (uniform in +-1/sqrt(fan_in) for
weights and biases), drawn from an explicit ``torch.Generator``.

Parameters are a ``dict[str, Tensor]`` (names are the safetensors keys):

* ``coef.W{l}`` ``[G, in, out]``, ``coef.b{l}`` ``[G, 1, out]`` - coefficient MLP layers,
  the last one outputs the K basis coefficients.
* QMIX only, stacked over R: ``mix.{w1a,w1b,b1,w2a,w2b,va,vb}.{W,b}``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

Params = dict[str, torch.Tensor]
N_AGENTS = 2


def _uniform(shape: tuple[int, ...], bound: float, gen: torch.Generator) -> torch.Tensor:
    return (torch.rand(shape, generator=gen) * 2.0 - 1.0) * bound


def init_linear(
    params: Params, name: str, groups: int, fan_in: int, fan_out: int, gen: torch.Generator
) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    params[f"{name}.W"] = _uniform((groups, fan_in, fan_out), bound, gen)
    params[f"{name}.b"] = _uniform((groups, 1, fan_out), bound, gen)


def linear(params: Params, name: str, x: torch.Tensor) -> torch.Tensor:
    """``x [G, B, in] @ W [G, in, out] + b`` as one batched product."""
    return torch.baddbmm(params[f"{name}.b"], x, params[f"{name}.W"])


def init_coefficient_nets(
    replicates: int,
    state_dim: int,
    k: int,
    hidden_layers: int,
    hidden_width: int,
    gen: torch.Generator,
) -> Params:
    """Per-agent coefficient networks C_i(s), stacked over G = 2R groups."""
    params: Params = {}
    sizes = [state_dim] + [hidden_width] * hidden_layers + [k]
    for layer, (fi, fo) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        init_linear(params, f"coef.{layer}", N_AGENTS * replicates, fi, fo, gen)
    return params


def n_coef_layers(params: Params) -> int:
    return sum(1 for n in params if n.startswith("coef.") and n.endswith(".W"))


def coefficients(params: Params, states: torch.Tensor, activation: str = "tanh") -> torch.Tensor:
    """C_i(s) for every replicate and agent.

    ``states`` is ``[R, B, S]`` (each replicate may see its own batch; both
    agents of a replicate see the same one) and the result is ``[R, 2, B, K]``.
    """
    r, b, s = states.shape
    x = states[:, None].expand(r, N_AGENTS, b, s).reshape(r * N_AGENTS, b, s)
    act = torch.tanh if activation == "tanh" else torch.relu
    n = n_coef_layers(params)
    for layer in range(n):
        x = linear(params, f"coef.{layer}", x)
        if layer < n - 1:
            x = act(x)
    return x.reshape(r, N_AGENTS, b, -1)


# --- mixers ------------------------------------------------------------------


def init_qmix(
    replicates: int, state_dim: int, embed: int, hyper: int, gen: torch.Generator
) -> Params:
    """QMIX hypernetworks (Rashid et al. 2018): mixing weights are functions of the state."""
    p: Params = {}
    init_linear(p, "mix.w1a", replicates, state_dim, hyper, gen)
    init_linear(p, "mix.w1b", replicates, hyper, N_AGENTS * embed, gen)
    init_linear(p, "mix.b1", replicates, state_dim, embed, gen)
    init_linear(p, "mix.w2a", replicates, state_dim, hyper, gen)
    init_linear(p, "mix.w2b", replicates, hyper, embed, gen)
    init_linear(p, "mix.va", replicates, state_dim, embed, gen)
    init_linear(p, "mix.vb", replicates, embed, 1, gen)
    return p


def mix_vdn(agent_q: torch.Tensor) -> torch.Tensor:
    """VDN: ``Q_total = sum_i Q_i``; ``agent_q [R, 2, B] -> [R, B]``."""
    return agent_q.sum(dim=1)


def qmix_weights(params: Params, states: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Hypernetwork outputs for states ``[R, B, S]``: |W1| [R, B, 2, E], b1 [R, B, E], |W2| [R, B, E], V [R, B]."""
    r, b, _ = states.shape
    w1 = (
        linear(params, "mix.w1b", torch.relu(linear(params, "mix.w1a", states)))
        .abs()
        .reshape(r, b, N_AGENTS, -1)
    )
    b1 = linear(params, "mix.b1", states)
    w2 = linear(params, "mix.w2b", torch.relu(linear(params, "mix.w2a", states))).abs()
    v = linear(params, "mix.vb", torch.relu(linear(params, "mix.va", states)))[..., 0]
    return w1, b1, w2, v


def mix_qmix(params: Params, agent_q: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
    """QMIX: ``Q_total = elu(q^T |W1(s)| + b1(s)) |W2(s)| + V(s)``.

    ``|.|`` makes every mixing weight non-negative, so ``dQ_total/dQ_i >= 0``:
    the total is monotonic in each agent's Q and the joint argmax is the
    per-agent argmax.  ``agent_q [R, 2, B]``, ``states [R, B, S]`` -> ``[R, B]``.
    """
    w1, b1, w2, v = qmix_weights(params, states)
    q = agent_q.permute(0, 2, 1)  # [R, B, 2]
    hidden = F.elu(torch.einsum("rba,rbae->rbe", q, w1) + b1)
    return (hidden * w2).sum(-1) + v


def mix(mixer: str, params: Params, agent_q: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
    return mix_vdn(agent_q) if mixer == "vdn" else mix_qmix(params, agent_q, states)


def expected_shapes(config, state_dim: int) -> dict[str, tuple[int, ...]]:  # noqa: ANN001 (MQFConfig; avoids an import cycle)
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


def init_params_shapes_check(config, state_dim: int, tensors: Params) -> None:  # noqa: ANN001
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
