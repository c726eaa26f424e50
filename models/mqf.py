"""Offline Mixed Q-Functionals: the update and the training generator.

Implements the seed paper's offline MQF (Findik, Coco & Azadeh, "Investigating Adaptive
Tuning of Assistive Exoskeletons using Offline Reinforcement Learning: Challenges and
Insights", section "Proposed Method", eqs. e_TD and y; ``docs/design/mqf.md``) after
Findik et al. 2024 (arXiv 2402.07752):

    Q_i(s, a)  = C_i(s)^T Phi(a)                                   (Q-functional per agent)
    Q_total    = sum_i Q_i (VDN) | QMIX(s, Q_1, Q_2) (monotonic)
    y          = sum_i r^i + gamma * max_a' Q_total(s', a'; w_TN)
    e_TD       = mean_batch (Q_total(s, a; w_PN) - y)^2            (paper: sum; the mean only rescales lr)
    w_TN      <- tau w_PN + (1 - tau) w_TN  after every gradient step

Deviations from the public code, on purpose: both agents are trained on the
*same* sampled transition indices (joint transitions; the public code samples
two buffers independently, which misaligns the agents), the end of a
recording is a time-out (bootstrap everywhere), and the max over a' can also
be exact (polynomial/Legendre) or restricted to the recorded thresholds.

Because the mixers are monotonic, ``max_a' Q_total(s', a') = mix(max_a1 Q_1,
max_a2 Q_2)``: the joint max is taken per agent.

R replicates train together (one ``models.networks.MQFNet``, stacked weights).

Convergence (legacy rule, ``estimator=legacy``): every ``eval_interval`` updates the static recommendation
is evaluated, by default on the Polyak-averaged *target* weights
(``eval_weights``; the public code reads the online ones), and training stops
when the last ``converge_window`` evaluations agree within
``converge_tolerance`` units.  The target weights are an exponential moving
average of the online weights, so the watched argmax does not jump with each
minibatch's noise; the stored model uses the same weights.  New models
(``estimator=fqe``) stop when the values and the validation TD errors have
settled instead (:func:`settled`).
"""

from __future__ import annotations

import copy
import math
import random
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from models.basis import Basis
from models.config import MQFConfig
from models.data import Scaling, TransitionSet
from models.networks import MQFNet

# --- seeding -----------------------------------------------------------------


def seed_everything(seed: int) -> tuple[np.random.Generator, torch.Generator]:
    """The one seeding block: global RNGs (for any library code) and the explicit generators we use."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    np_rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    return np_rng, gen


@contextmanager
def torch_runtime(threads: int, deterministic: bool) -> Iterator[None]:
    """Set torch threads / deterministic algorithms for a block and restore them afterwards."""
    old_threads = torch.get_num_threads()
    old_det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(deterministic)
    try:
        yield
    finally:
        torch.set_num_threads(old_threads)
        torch.use_deterministic_algorithms(old_det)


# --- small pure functions ----------------------------------------------------


def compute_target(
    rewards: torch.Tensor, next_total: torch.Tensor | None, gamma: float
) -> torch.Tensor:
    """y = sum_i r^i + gamma * max Q_total(s'); time-outs bootstrap, so there is no done mask."""
    y = rewards.sum(-1)
    return y if next_total is None else y + gamma * next_total


def compute_td_loss(
    q_total: torch.Tensor, y: torch.Tensor, loss: str, delta: float
) -> torch.Tensor:
    """Per-replicate TD loss ``[R]``: mean over the batch of squared (paper) or Huber (public code) error."""
    if loss == "squared":
        return ((q_total - y) ** 2).mean(-1)
    return F.huber_loss(q_total, y, reduction="none", delta=delta).mean(-1)


def compute_conservative(
    coeffs: torch.Tensor, basis: Basis, samples: torch.Tensor, q_data: torch.Tensor
) -> torch.Tensor:
    """Per-replicate ``sum_i mean_B [logsumexp_a Q_i(s, a) - log N - Q_i(s, a_data)]`` ``[R]``.

    Pushes down Q at unrecorded actions relative to the recorded one (CQL(H)
    with a uniform proposal); ``- log N`` makes it 0 when Q is flat.
    """
    q_all = coeffs @ basis.phi(samples).T  # [R, 2, B, N]
    gap = torch.logsumexp(q_all, dim=-1) - math.log(samples.numel()) - q_data
    return gap.mean(-1).sum(-1)


# --- the learner -------------------------------------------------------------


@dataclass
class TrainData:
    """Transition tensors plus per-replicate sampling pools (indices into the arrays)."""

    states: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_states: torch.Tensor
    pools: torch.Tensor  # [R, L] int64, padded
    pool_sizes: torch.Tensor  # [R] int64
    support: tuple[torch.Tensor, torch.Tensor]  # scaled thresholds present, per agent


def make_train_data(
    ts: TransitionSet, train_pos: np.ndarray, config: MQFConfig, np_rng: np.random.Generator
) -> TrainData:
    """Pools: all training transitions for every replicate (seed mode) or a bootstrap resample of episodes."""
    r = config.replicates
    by_ep = {int(p): np.flatnonzero(ts.episode_index == p) for p in train_pos}
    all_idx = (
        np.concatenate([by_ep[int(p)] for p in train_pos])
        if len(train_pos)
        else np.zeros(0, np.int64)
    )
    if len(all_idx) == 0:
        raise ValueError("no training transitions")
    pools = []
    for _ in range(r):
        if config.replicate_mode == "bootstrap":
            pick = np_rng.choice(train_pos, size=len(train_pos), replace=True)
            pools.append(np.concatenate([by_ep[int(p)] for p in pick]))
        else:
            pools.append(all_idx)
    return pack_train_data(ts, pools, all_idx)


def pack_train_data(ts: TransitionSet, pools: list[np.ndarray], all_idx: np.ndarray) -> TrainData:
    """Tensors for training: one row of transition indices per replicate (zero-padded to the
    longest, with its length), and the per-muscle actions present among ``all_idx``."""
    size = max(len(p) for p in pools)
    padded = np.zeros((len(pools), size), np.int64)
    for i, p in enumerate(pools):
        padded[i, : len(p)] = p
    train_actions = ts.actions[all_idx]
    support = tuple(torch.from_numpy(np.unique(train_actions[:, i])).float() for i in (0, 1))
    return TrainData(
        torch.from_numpy(ts.states),
        torch.from_numpy(ts.actions),
        torch.from_numpy(ts.rewards),
        torch.from_numpy(ts.next_states),
        torch.from_numpy(padded),
        torch.tensor([len(p) for p in pools], dtype=torch.int64),
        support,  # type: ignore[arg-type]
    )


class MQFLearner:
    """R stacked replicates of the two-agent MQF with their target networks and one Adam."""

    #: Bootstrap at the transition's own action instead of the max (fitted Q evaluation).
    hold_action = False

    def __init__(self, config: MQFConfig, state_dim: int, gen: torch.Generator) -> None:
        self.config = config
        self.gen = gen
        self.net = MQFNet(config, state_dim, gen)  # the online weights (what Adam updates)
        self.target_net = copy.deepcopy(self.net).requires_grad_(False)
        self.basis = self.net.basis
        self.params = dict(self.net.named_parameters())
        self.target = dict(self.target_net.named_parameters())
        self.names = sorted(self.params)
        self.optim = torch.optim.Adam(
            [self.params[n] for n in self.names], lr=config.lr, foreach=True
        )
        self.step = 0

    # one gradient step on the batch idx [R, B] ------------------------------
    def update(self, data: TrainData, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        c = self.config
        s, a, r, s2 = data.states[idx], data.actions[idx], data.rewards[idx], data.next_states[idx]
        need_samples = c.max_method == "sampled" or c.conservative_alpha > 0
        samples = (
            torch.rand(c.n_action_samples, generator=self.gen) * 2.0 - 1.0 if need_samples else None
        )

        with torch.no_grad():
            next_total = None
            if c.gamma > 0:  # with gamma = 0 the target is the reward; skip the target forward
                next_total = self.next_value(s2, a, samples, data)
            y = compute_target(r, next_total, c.gamma)

        q_total, q_agent, coeffs = self.net.evaluate(s, a)
        td = compute_td_loss(q_total, y, c.loss, c.huber_delta)  # [R]
        loss = td.sum()  # replicates are independent: the sum keeps their gradients separate
        cons = None
        if c.conservative_alpha > 0:
            assert samples is not None
            cons = compute_conservative(coeffs, self.basis, samples, q_agent)
            loss = loss + c.conservative_alpha * cons.sum()

        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        if c.grad_clip > 0:
            self._clip_per_replicate(c.grad_clip)
        self.optim.step()
        with torch.no_grad():  # soft target update after every gradient step
            torch._foreach_lerp_(
                [self.target[n] for n in self.names], [self.params[n] for n in self.names], c.tau
            )
        self.step += 1
        out = {"td": td.detach(), "q": q_total.detach().mean(-1), "y": y.mean(-1)}
        if cons is not None:
            out["conservative"] = cons.detach()
        return out

    def next_value(
        self,
        s2: torch.Tensor,
        a: torch.Tensor,
        samples: torch.Tensor | None,
        data: TrainData,
    ) -> torch.Tensor:
        """The bootstrapped value of ``s'`` on the target weights ``[R, B]``: ``max_a'
        Q_total(s', a')``, or with ``hold_action`` (fitted Q evaluation, :mod:`models.fqe`)
        ``Q_total(s', a)`` at the transitions' own actions ``a``.
        """
        if self.hold_action:
            return self.target_net(s2, a)
        c = self.config
        return self.target_net.next_max(s2, c.max_method, samples=samples, support=data.support)

    def _clip_per_replicate(self, max_norm: float) -> None:
        rr = self.config.replicates
        sq = torch.zeros(rr)
        grads = {n: p.grad for n, p in self.params.items() if p.grad is not None}
        for g in grads.values():
            sq += g.reshape(rr, -1).pow(2).sum(-1)
        scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
        for g in grads.values():
            g.mul_(scale.reshape(rr, *[1] * (g.dim() - 1)).repeat_interleave(g.shape[0] // rr, 0))

    def sample_indices(self, data: TrainData) -> torch.Tensor:
        """[R, B] transition indices; both agents of a replicate use the same ones (joint transitions)."""
        b = self.config.batch_size
        u = torch.rand(self.config.replicates, b, generator=self.gen)
        pos = (u * data.pool_sizes[:, None]).long().clamp_max(data.pool_sizes[:, None] - 1)
        return data.pools.gather(1, pos)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The online weights (what the optimizer updates)."""
        return self.net.named_weights()

    def eval_net(self) -> MQFNet:
        """The network recommendations, the policy and the stored model use (``config.eval_weights``).

        ``target``: the Polyak-averaged target weights, an exponential moving
        average of the online weights over about ``1 / tau`` steps; they carry
        far less step-to-step SGD noise than the online weights, so the
        watched recommendation is stable (measurements: ``MQFConfig``'s module doc).
        ``online``: the weights of the last gradient step (public code).
        """
        return self.target_net if self.config.eval_weights == "target" else self.net


def greedy_stats(net: MQFNet, states: torch.Tensor, scaling: Scaling) -> dict[str, float]:
    """Mean/std of the greedy thresholds (device units, all replicates) on a batch of states [R, B, S]."""
    with torch.no_grad():
        a = net.greedy(states)  # [R, B, 2]
    out = {}
    for i, name in enumerate(("biceps", "triceps")):
        th = scaling.unscale_action(a[:, :, i].numpy(), i)
        out[f"greedy/{name}_mean"] = float(th.mean())
        out[f"greedy/{name}_std"] = float(th.std())
    return out


def converged(history: list[dict[str, tuple[float, float]]], window: int, tol: float) -> bool:
    """True when the last ``window`` recommendations all lie within ``tol`` units (per threshold) of the latest."""
    if len(history) < window:
        return False
    last = history[-1]
    for h in history[-window:]:
        for task, pair in last.items():
            if max(abs(pair[0] - h[task][0]), abs(pair[1] - h[task][1])) > tol:
                return False
    return True


def settled(history: list[dict[str, float]], window: int, tolerances: dict[str, float]) -> bool:
    """True when each watched quantity changed by at most its tolerance, relative to its latest
    value, over the last ``window`` evaluations: ``max_i |x_i - x_last| <= tol * |x_last|``.

    The rule for new models (``docs/design/outcomes.md``): the values and the TD errors
    settle, not only the argmax (which stops moving once pinned to a range edge
    while the value is still rising).  A quantity that is not finite never settles.
    """
    if len(history) < window:
        return False
    last = history[-1]
    for key, tol in tolerances.items():
        x_last = last[key]
        if not math.isfinite(x_last):
            return False
        for h in history[-window:]:
            if not abs(h[key] - x_last) <= tol * abs(x_last):
                return False
    return True


def iter_train(
    learner: MQFLearner,
    data: TrainData,
    scaling: Scaling,
    evaluate_recommendation: Callable[[MQFNet], dict[str, tuple[float, float]]],
    should_stop: Callable[[], bool] | None = None,
    *,
    companion: Callable[[], dict[str, torch.Tensor]] | None = None,
    watch: Callable[[], dict[str, float]] | None = None,
    tolerances: dict[str, float] | None = None,
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Training loop as a generator of ``(step, metrics)``.

    Yields every ``log_interval`` steps, after every recommendation
    evaluation, and once at the end (``metrics["done"] = True``).  The
    recommendation is evaluated on ``learner.eval_net()`` (the target
    weights by default) every ``eval_interval`` steps.  Without ``watch``
    (the legacy rule) training stops when the last ``converge_window``
    recommendations agree within ``converge_tolerance``.  With ``watch`` (new
    models) it stops when the quantities ``watch()`` returns at each evaluation
    have :func:`settled` within ``tolerances`` (key -> relative tolerance).
    ``companion()``, when given, runs one more learner's gradient step after
    each update (fitted Q evaluation); its outputs are averaged into the
    metrics as ``fqe/<key>``.  Stopping iterating (or ``should_stop()``
    returning True) cancels training; the learners keep the weights reached so far.
    """
    c = learner.config
    history: list[dict[str, tuple[float, float]]] = []
    watched: list[dict[str, float]] = []
    acc: dict[str, torch.Tensor] = {}
    n_acc = 0
    t0 = time.perf_counter()
    t_log, step_log = t0, 0
    stop_reason = "max_steps"
    is_converged = False
    metrics: dict[str, Any] = {}
    last_idx = None
    while learner.step < c.max_steps:
        if should_stop is not None and should_stop():
            stop_reason = "cancelled"
            break
        idx = learner.sample_indices(data)
        out = learner.update(data, idx)
        if companion is not None:
            out = out | {f"fqe/{k}": v for k, v in companion().items()}
        last_idx = idx
        for k, v in out.items():
            acc[k] = acc.get(k, 0) + v  # type: ignore[assignment]
        n_acc += 1
        step = learner.step
        do_eval = step % c.eval_interval == 0
        do_log = step % c.log_interval == 0 or do_eval or step == c.max_steps
        if do_eval:
            rec = evaluate_recommendation(learner.eval_net())
            history.append(rec)
            if watch is None:
                is_converged = step >= c.min_steps and converged(
                    history, c.converge_window, c.converge_tolerance
                )
            else:
                watched.append(watch())
                is_converged = step >= c.min_steps and settled(
                    watched, c.converge_window, tolerances or {}
                )
        if do_log:
            now = time.perf_counter()
            metrics = {
                "losses/td": float((acc["td"] / n_acc).mean()),
                "q/mean": float((acc["q"] / n_acc).mean()),
                "q/target_mean": float((acc["y"] / n_acc).mean()),
                "progress/step": step,
                "progress/max_steps": c.max_steps,
                "time/updates_per_s": (step - step_log) / max(now - t_log, 1e-9),
                "time/elapsed_s": now - t0,
                "converged": is_converged,
                "done": False,
            }
            if "conservative" in acc:
                metrics["losses/conservative"] = float((acc["conservative"] / n_acc).mean())
            for key in acc:
                if key.startswith("fqe/"):
                    metrics[key] = float((acc[key] / n_acc).mean())
            if watched:
                metrics.update({f"watch/{k}": v for k, v in watched[-1].items()})
            metrics.update(greedy_stats(learner.eval_net(), data.states[last_idx], scaling))
            if history:
                for task, (tb, tt) in history[-1].items():
                    metrics[f"recommendation/{task}/biceps"] = float(tb)
                    metrics[f"recommendation/{task}/triceps"] = float(tt)
                metrics["recommendation/evaluations"] = len(history)
            acc, n_acc, t_log, step_log = {}, 0, now, step
            if is_converged:
                stop_reason = "converged"
                metrics["stop_reason"] = stop_reason
            yield step, metrics
        if is_converged:
            break
    final = dict(metrics)
    final.update(
        {
            "done": True,
            "converged": is_converged,
            "stop_reason": stop_reason,
            "progress/step": learner.step,
            "progress/max_steps": c.max_steps,
            "time/elapsed_s": time.perf_counter() - t0,
            "recommendation/history": [
                {t: [float(x) for x in p] for t, p in h.items()} for h in history
            ],
        }
    )
    if watch is not None:
        final["watch/history"] = watched
    yield learner.step, final
