"""Recommendations and the dynamic policy (spec: docs/design/mqf.md).

* Static pair per task: on the step-``grid_step`` grid inside the trained
  range, the pair maximising the mean of ``Q_total(s, a)`` over that task's
  states, for the replicate-averaged value (the ensemble).
* Confidence: share of replicates whose own best pair lies within
  ``confidence_radius`` (Euclidean, threshold units) of the reported pair.
* Support: nearest recorded pair (Euclidean), episodes recorded there,
  ``never_recorded`` when the reported pair itself was not recorded.
* Alternatives: the best pairs at least ``alternative_min_distance`` from the
  recommended pair and from each other (greedy in value order).
* Evaluation (d3rlpy-style, on held-out episodes) is :mod:`models.evaluation`.
* Dynamic policy: ``th_i(s) = argmax_a Q_i(s, a)`` in device units.

The computations return plain JSON-able Python (floats, ints, str, lists,
dicts, None): that is what a model's manifest stores. :class:`Recommendation`
(with :class:`Support` and :class:`Alternative`) is the typed reading of one
stored task recommendation that the API and the CLI present.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from models.basis import greedy_action
from models.config import MQFConfig
from models.data import Scaling
from models.episode import Episode
from models.fqe import DELTA_SHARE
from models.networks import MQFNet, QMixer
from models.recommendation import Alternative, Recommendation, Support, support_of

__all__ = ["Alternative", "Recommendation", "Support"]  # and the functions below

CHUNK_STATES = 64  # QMIX grid evaluation: states per chunk (bounds memory)


def threshold_grid(lo: float, hi: float, step: float) -> np.ndarray:
    n = int(math.floor((hi - lo) / step + 1e-9))
    return lo + step * np.arange(n + 1)


def grid_values(
    net: MQFNet,
    states: torch.Tensor,
    scaling: Scaling,
    grid_b: np.ndarray,
    grid_t: np.ndarray,
) -> np.ndarray:
    """Mean over ``states [n, S]`` of Q_total(s, (b, t)) for every replicate and grid pair: ``[R, nb, nt]``."""
    r, basis = net.replicates, net.basis
    ab = torch.from_numpy(scaling.scale_actions(grid_b, scaling.biceps_range[0])[:, 0].copy())
    at = torch.from_numpy(scaling.scale_actions(scaling.triceps_range[0], grid_t)[:, 1].copy())
    with torch.no_grad():
        x = states[None].expand(r, *states.shape)
        coeffs = net.coefficients(x)  # [R, 2, n, K]
        if not isinstance(net.mix, QMixer):
            # VDN is separable and Q is linear in the coefficients: mean over states commutes.
            cm = coeffs.mean(dim=2)  # [R, 2, K]
            qb = cm[:, 0] @ basis.phi(ab).T  # [R, nb]
            qt = cm[:, 1] @ basis.phi(at).T  # [R, nt]
            return (qb[:, :, None] + qt[:, None, :]).double().numpy()
        qb = coeffs[:, 0] @ basis.phi(ab).T  # [R, n, nb]
        qt = coeffs[:, 1] @ basis.phi(at).T  # [R, n, nt]
        w1, b1, w2, v = net.mix.weights(x)  # hypernetworks once per state
        total = torch.zeros(r, len(ab), len(at), dtype=torch.float64)
        n = states.shape[0]
        for i in range(0, n, CHUNK_STATES):
            sl = slice(i, i + CHUNK_STATES)
            # hidden[r, m, b, t, e] = elu(Q_b * |W1_b| + Q_t * |W1_t| + b1), all grid pairs at once
            hidden = F.elu(
                qb[:, sl, :, None, None] * w1[:, sl, None, None, 0, :]
                + qt[:, sl, None, :, None] * w1[:, sl, None, None, 1, :]
                + b1[:, sl, None, None, :]
            )
            q_tot = (hidden * w2[:, sl, None, None, :]).sum(-1) + v[:, sl, None, None]
            total += q_tot.sum(1).double()
        return (total / n).numpy()


def _pairs_count(episodes: list[Episode]) -> dict[tuple[float, float], int]:
    out: dict[tuple[float, float], int] = {}
    for e in episodes:
        out[e.pair] = out.get(e.pair, 0) + 1
    return out


def data_support(pair: tuple[float, float], episodes: list[Episode]) -> dict[str, Any]:
    return support_of(pair, _pairs_count(episodes))


def _alternatives(
    ranked: Iterable[tuple[tuple[float, float], float]],
    best: tuple[float, float],
    config: MQFConfig,
    episodes: list[Episode],
) -> list[dict[str, Any]]:
    """The best of ``ranked`` (pairs with their values, best first) at least
    ``alternative_min_distance`` from the recommended pair and from each other (greedy)."""
    chosen = [best]
    alts: list[dict[str, Any]] = []
    for cand, value in ranked:
        if len(alts) >= config.alternatives:
            break
        if all(
            math.hypot(cand[0] - c[0], cand[1] - c[1]) >= config.alternative_min_distance - 1e-9
            for c in chosen
        ):
            chosen.append(cand)
            alts.append(
                {
                    "biceps_threshold": cand[0],
                    "triceps_threshold": cand[1],
                    "value": value,
                    "support": data_support(cand, episodes),
                }
            )
    return alts


def recommend_from_values(
    values: np.ndarray,
    grid_b: np.ndarray,
    grid_t: np.ndarray,
    config: MQFConfig,
    episodes: list[Episode],
) -> dict[str, Any]:
    """Static recommendation, confidence, support and alternatives from ``values [R, nb, nt]``."""
    ens = values.mean(axis=0)
    ib, it = np.unravel_index(int(np.argmax(ens)), ens.shape)
    best = (float(grid_b[ib]), float(grid_t[it]))
    rep_pairs = []
    for r in range(values.shape[0]):
        jb, jt = np.unravel_index(int(np.argmax(values[r])), ens.shape)
        rep_pairs.append([float(grid_b[jb]), float(grid_t[jt])])
    agree = [
        math.hypot(p[0] - best[0], p[1] - best[1]) <= config.confidence_radius + 1e-9
        for p in rep_pairs
    ]
    order = np.argsort(-ens, axis=None, kind="stable")
    cells = (np.unravel_index(int(flat), ens.shape) for flat in order)
    alts = _alternatives(
        (((float(grid_b[jb]), float(grid_t[jt])), float(ens[jb, jt])) for jb, jt in cells),
        best,
        config,
        episodes,
    )
    return {
        "biceps_threshold": best[0],
        "triceps_threshold": best[1],
        "value": float(ens[ib, it]),
        "value_definition": "mean over the task's recorded states of Q_total(s, pair), replicate average",
        "confidence": float(np.mean(agree)),
        "confidence_definition": (
            f"share of {values.shape[0]} replicates whose own best pair lies within "
            f"{config.confidence_radius:g} threshold units (Euclidean) of this pair"
        ),
        "replicate_pairs": rep_pairs,
        "support": data_support(best, episodes),
        "alternatives": alts,
        "grid_step": float(config.grid_step),
    }


def recommend_from_pair_values(
    values: list[dict[str, Any]],
    config: MQFConfig,
    episodes: list[Episode],
    replicate_best: list[list[float]],
) -> dict[str, Any]:
    """Static recommendation from fitted Q evaluation (:mod:`models.fqe`): the recorded pair of
    highest value, ``confidence`` its ``p_within_delta``, alternatives among the recorded pairs."""
    order = sorted(range(len(values)), key=lambda j: -values[j]["mean"])
    top = values[order[0]]
    best = (top["biceps_threshold"], top["triceps_threshold"])
    ranked = (values[j] for j in order[1:])
    alts = _alternatives(
        (((v["biceps_threshold"], v["triceps_threshold"]), v["mean"]) for v in ranked),
        best,
        config,
        episodes,
    )
    start = (
        "every episode's first sample"
        if config.fqe_start == "all"
        else "the pair's own episodes' first samples"
    )
    return {
        "biceps_threshold": best[0],
        "triceps_threshold": best[1],
        "value": top["mean"],
        "value_interval": {"mean": top["mean"], "ci_low": top["ci_low"], "ci_high": top["ci_high"]},
        "value_definition": (
            "fitted Q evaluation: expected discounted return of holding this pair for the whole "
            f"episode, averaged over {start} of the task (clinical reward unless stated)"
        ),
        "confidence": top["p_within_delta"],
        "confidence_definition": (
            f"share of {config.fqe_replicates} bootstrap replicates (episodes resampled within each "
            f"pair) in which this pair's value is within delta = {DELTA_SHARE:g} x |median - best| "
            "of that replicate's best recorded pair"
        ),
        "estimator": "fqe",
        "replicate_pairs": replicate_best,
        "support": data_support(best, episodes),
        "alternatives": alts,
        "grid_step": float(config.grid_step),
    }


def policy_thresholds(net: MQFNet, scaling: Scaling, states: torch.Tensor) -> np.ndarray:
    """Dynamic policy ``th_i(s) = argmax_a Q_i(s, a)`` (replicate-averaged Q_i) in device units: ``[n, 2]``."""
    with torch.no_grad():
        x = states[None].expand(net.replicates, *states.shape)
        coeffs = net.coefficients(x).mean(dim=0)  # [2, n, K]
        a = greedy_action(coeffs, net.basis).double().numpy()  # [2, n]
    out = np.stack([scaling.unscale_action(a[0], 0), scaling.unscale_action(a[1], 1)], axis=1)
    out[:, 0] = np.clip(out[:, 0], *scaling.biceps_range)
    out[:, 1] = np.clip(out[:, 1], *scaling.triceps_range)
    return out
