"""Fitted Q evaluation of holding a recorded pair (``estimator=fqe``).

``docs/design/outcomes.md`` ("The value of a static pair"): every recorded pair is
an on-policy sample of itself held fixed, so the value of recommending pair
``p`` is the expected return with ``p`` held for the whole episode.  Fitted Q
evaluation learns it with the same Q-functional as MQF (``Q(s, a) =
mix(C_i(s)^T Phi(a_i))``, the config's basis, order, mixer and widths) but the
target holds the action instead of maximising it::

    y        = r + gamma * Q(s', a; w_target)     a = the transition's own pair
    value(p) = mean over start states s0 of Q(s0, p)

One network serves all pairs (it shares strength through the basis over the
thresholds), but it is only ever asked about the pairs that were recorded and
only at start states: the dynamic Q is never averaged over states recorded
under other pairs.

Start states (``fqe_start``): ``all`` (shipped) averages over the first sample
of every episode of the task; ``own`` over the first samples of ``p``'s own
episodes.  Both are reported.  We recommend from ``all``: an episode's first
sample is recorded before its pair has acted, so every episode's start comes
from the same distribution whatever its pair; averaging over all of them uses
ten to fifty times more states and compares every pair on the *same* states
(their differences carry no start-state noise).

Uncertainty: ``fqe_replicates`` networks train together (stacked like MQF's
replicates), each on a bootstrap resample of the training episodes drawn
*within each pair* (every pair keeps its episode count, so no pair loses its
data; a pair with one training episode keeps it in every resample, so its
interval then shows training noise only: ``summary()["interval_note"]`` says
so).  The point value is the replicate mean; the interval is
``mean +- t_0.975(R-1) * sd`` across replicates (the bootstrap spread estimates
the standard error; the t quantile widens it for few replicates).  ``p_best``
and ``p_within_delta`` are the shares of replicates in which the pair is the
best, or within ``delta = 0.05 * |median - best|`` of the replicate's best
(the design's delta, on the replicate means).

API::

    fqe = FittedQEvaluation(ts, train_pos, val_pos, scaling, config, tasks)
    fqe.step()                         # one gradient step (same update as MQF, action held)
    fqe.replicate_best(task)           # each replicate's best recorded pair
    fqe.pair_values(task)              # [{biceps_threshold, triceps_threshold, mean, ci_low,
                                       #   ci_high, episodes, own, p_best, p_within_delta}]
    fqe.validation()                   # {"td_error", "value_mean", "held_out"}
    bellman_check(config, net, batch, hold=True)  # TD error and mean Q of a batch (models.evaluation)
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from models.config import MQFConfig
from models.data import Scaling, TransitionSet
from models.evaluation import Batch, bellman_check
from models.mqf import MQFLearner, TrainData, pack_train_data
from models.networks import MQFNet
from models.stats import t975

DELTA_SHARE = 0.05  # delta = DELTA_SHARE * |median - best| of the pairs' values (design)


def fqe_config(config: MQFConfig) -> MQFConfig:
    """The evaluator's settings: the model's, with its own replicates and tau and no maximisation.

    ``max_method=in_support`` only keeps the config valid for every basis: fitted Q
    evaluation never maximises, so no action samples are drawn.
    """
    return dataclasses.replace(
        config,
        replicates=config.fqe_replicates,
        tau=config.fqe_tau,
        replicate_mode="bootstrap",
        max_method="in_support",
        conservative_alpha=0.0,
    )


class FQELearner(MQFLearner):
    """MQF's update with the bootstrapped action held at the transition's own pair."""

    hold_action = True


def pair_pools(
    ts: TransitionSet, train_pos: np.ndarray, replicates: int, rng: np.random.Generator
) -> TrainData:
    """Per replicate, the transitions of a bootstrap resample of each pair's training episodes."""
    by_ep = {int(p): np.flatnonzero(ts.episode_index == p) for p in train_pos}
    if not any(len(v) for v in by_ep.values()):
        raise ValueError("no training transitions")
    by_pair: dict[tuple[float, float], list[int]] = {}
    for p in train_pos:
        by_pair.setdefault(ts.episodes[int(p)].pair, []).append(int(p))
    pools = []
    for _ in range(replicates):
        pick: list[int] = []
        for pair in sorted(by_pair):
            eps = np.array(by_pair[pair])
            pick.extend(rng.choice(eps, size=len(eps), replace=True).tolist())
        pools.append(np.concatenate([by_ep[p] for p in pick]))
    all_idx = np.concatenate([by_ep[int(p)] for p in train_pos])
    return pack_train_data(ts, pools, all_idx)


def _interval(values: np.ndarray) -> tuple[float, float | None, float | None]:
    """(mean, ci_low, ci_high) across replicates; no interval from one replicate."""
    m = float(values.mean())
    if len(values) < 2:
        return m, None, None
    half = t975(len(values) - 1) * float(values.std(ddof=1))
    return m, m - half, m + half


class FittedQEvaluation:
    """Fitted Q evaluation of every recorded pair held fixed, trained step by step."""

    def __init__(
        self,
        ts: TransitionSet,
        train_pos: np.ndarray,
        val_pos: np.ndarray,
        scaling: Scaling,
        config: MQFConfig,
        tasks: tuple[str, ...],
    ) -> None:
        self.config = fqe_config(config)
        self.model_config = config
        self.scaling = scaling
        self.tasks = tasks
        self.episodes = ts.episodes
        # its own random streams: the dynamic model's are those of the legacy path
        rng = np.random.default_rng([config.seed, 0xF0E])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        self.learner = FQELearner(self.config, scaling.state_dim, gen)
        self.data = pair_pools(ts, train_pos, self.config.replicates, rng)
        counts: dict[tuple[float, float], int] = {}
        for pos in train_pos:
            pair = ts.episodes[int(pos)].pair
            counts[pair] = counts.get(pair, 0) + 1
        #: Fewest training episodes of any pair: below 2 the resample of that pair is its data.
        self.min_train_episodes = min(counts.values())
        held = len(val_pos) > 0
        self.batch = Batch.of(ts, val_pos if held else train_pos, held, config.eval_max_states, rng)
        self._starts = {t: self._start_states(t) for t in tasks}

    def _start_states(self, task: str) -> tuple[torch.Tensor, list[tuple[float, float]]]:
        eps = [e for e in self.episodes if str(e.task) == task and len(e) > 0]
        s0 = np.concatenate(
            [
                self.scaling.scale_states(
                    e.angle_deg[:1],
                    e.biceps_effort[:1],
                    e.triceps_effort[:1],
                    task if self.scaling.tasks else None,
                )
                for e in eps
            ]
        )
        return torch.from_numpy(s0), [e.pair for e in eps]

    def step(self) -> dict[str, torch.Tensor]:
        """One gradient step of every replicate."""
        return self.learner.update(self.data, self.learner.sample_indices(self.data))

    def net(self) -> MQFNet:
        return self.learner.eval_net()

    def start_values(self, task: str, net: MQFNet | None = None) -> np.ndarray:
        """``Q_r(s0, p)`` for every replicate, start state and recorded pair: ``[R, n_starts, n_pairs]``."""
        c = self.config
        p = net if net is not None else self.net()
        s0, _ = self._starts[task]
        pairs = self.recorded_pairs(task)
        ab = self.scaling.scale_actions(
            np.array([q[0] for q in pairs]), np.array([q[1] for q in pairs])
        )
        n, m, r = s0.shape[0], len(pairs), c.replicates
        basis = p.basis
        with torch.no_grad():
            x0 = s0[None].expand(r, *s0.shape)
            coeffs = p.coefficients(x0)  # [R, 2, n, K]
            if c.mixer == "vdn":  # separable: one coefficient pass over the starts, then the basis
                a = torch.from_numpy(ab)
                qb = coeffs[:, 0] @ basis.phi(a[:, 0]).T  # [R, n, m]
                qt = coeffs[:, 1] @ basis.phi(a[:, 1]).T
                return (qb + qt).double().numpy()
            states = s0[:, None, :].expand(n, m, s0.shape[1]).reshape(n * m, -1)
            actions = torch.from_numpy(np.tile(ab, (n, 1)))
            x = states[None].expand(r, *states.shape)
            q = p(x, actions[None].expand(r, *actions.shape))
        return q.reshape(r, n, m).double().numpy()

    def recorded_pairs(self, task: str) -> list[tuple[float, float]]:
        return sorted(set(self._starts[task][1]))

    def replicate_values(self, task: str, net: MQFNet | None = None) -> dict[str, np.ndarray]:
        """Per replicate and recorded pair ``[R, m]``: the value over ``all`` start states, over the
        pair's ``own``, and the one the model uses (``chosen``); ``episodes [m]`` per pair."""
        q = self.start_values(task, net)  # [R, n, m]
        pairs = self.recorded_pairs(task)
        own_mask = np.array([[ep == p for p in pairs] for ep in self._starts[task][1]])  # [n, m]
        v_all = q.mean(axis=1)
        v_own = (q * own_mask[None]).sum(axis=1) / own_mask.sum(axis=0)[None]
        chosen = v_all if self.model_config.fqe_start == "all" else v_own
        return {"all": v_all, "own": v_own, "chosen": chosen, "episodes": own_mask.sum(axis=0)}

    def replicate_best(self, task: str, net: MQFNet | None = None) -> list[list[float]]:
        """Each replicate's best recorded pair."""
        pairs = self.recorded_pairs(task)
        best = self.replicate_values(task, net)["chosen"].argmax(axis=1)
        return [[float(x) for x in pairs[int(j)]] for j in best]

    def pair_values(self, task: str, net: MQFNet | None = None) -> list[dict[str, Any]]:
        """The value of holding each recorded pair of ``task``, with its interval (module doc)."""
        rv = self.replicate_values(task, net)
        pairs = self.recorded_pairs(task)
        v_all, v_own, chosen = rv["all"], rv["own"], rv["chosen"]
        means = chosen.mean(axis=0)
        delta = DELTA_SHARE * abs(float(np.median(means)) - float(means.max()))
        best_r = chosen.max(axis=1, keepdims=True)
        p_best = np.bincount(chosen.argmax(axis=1), minlength=len(pairs)) / chosen.shape[0]
        p_within = (chosen >= best_r - delta - 1e-12).mean(axis=0)
        out = []
        for j, (b, t) in enumerate(pairs):
            mean, lo, hi = _interval(chosen[:, j])
            o_mean, o_lo, o_hi = _interval(v_own[:, j])
            a_mean, a_lo, a_hi = _interval(v_all[:, j])
            out.append(
                {
                    "biceps_threshold": float(b),
                    "triceps_threshold": float(t),
                    "mean": mean,
                    "ci_low": lo,
                    "ci_high": hi,
                    "episodes": int(rv["episodes"][j]),
                    "start": self.model_config.fqe_start,
                    "all_starts": {"mean": a_mean, "ci_low": a_lo, "ci_high": a_hi},
                    "own_starts": {"mean": o_mean, "ci_low": o_lo, "ci_high": o_hi},
                    "p_best": float(p_best[j]),
                    "p_within_delta": float(p_within[j]),
                }
            )
        return out

    def validation(self, net: MQFNet | None = None) -> dict[str, Any]:
        """TD error with the action held and mean Q on the held-out (else training) transitions."""
        p = net if net is not None else self.net()
        out: dict[str, Any] = bellman_check(self.config, p, self.batch, hold=True)
        out["held_out"] = self.batch.held_out
        return out

    def summary(self) -> dict[str, Any]:
        """What the model's evaluation records about the evaluator (definitions included)."""
        c = self.config
        v = self.validation()
        return {
            "estimator": "fqe",
            "replicates": c.replicates,
            "start": self.model_config.fqe_start,
            "steps": int(self.learner.step),
            "td_error": v["td_error"],
            "value_mean": v["value_mean"],
            "held_out": v["held_out"],
            "delta_share": DELTA_SHARE,
            "min_train_episodes_per_pair": self.min_train_episodes,
            "interval_note": (
                None
                if self.min_train_episodes >= 2
                else "a pair with one training episode cannot be resampled: its interval and "
                "p_within_delta reflect training noise only, not what another episode would show"
            ),
            "definition": (
                "value of holding a pair for the whole episode: fitted Q evaluation (target "
                "r + gamma * Q(s', same pair)), averaged over the first sample of "
                + (
                    "every episode of the task"
                    if self.model_config.fqe_start == "all"
                    else "the pair's own episodes"
                )
                + f"; interval: mean +- t(0.975, R-1) x sd over {c.replicates} replicates, each "
                "trained on a bootstrap resample of every pair's episodes"
            ),
            "td_error_definition": (
                "mean (Q(s, a) - r - gamma Q(s', a))^2 with the action held, on "
                + ("held-out" if v["held_out"] else "training (too few episodes to hold any out)")
                + " transitions"
            ),
        }


__all__ = [
    "DELTA_SHARE",
    "Batch",
    "FQELearner",
    "FittedQEvaluation",
    "bellman_check",
    "fqe_config",
    "pair_pools",
]
