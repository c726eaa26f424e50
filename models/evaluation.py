"""Offline evaluation of a trained model on recorded transitions (no new sessions).

* ``offline_evaluation``: d3rlpy-style evaluators on held-out (else training) episodes:
  TD error, average value, per recorded pair predicted against observed reward, the
  rank correlation; ``method`` says in words what was done (``evaluation_method``,
  built from the facts: held out or not, how many episodes, which estimator).
* ``Batch`` and ``bellman_check``: a fixed batch of transitions and the TD error and
  mean Q of one set of weights on it, with the action held (fitted Q evaluation,
  :mod:`models.fqe`) or maximised (MQF); the convergence watch and FQE's validation.

Fitted Q evaluation itself (the value of holding a recorded pair) is :mod:`models.fqe`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from models.config import MQFConfig
from models.data import TransitionSet
from models.networks import MQFNet
from models.stats import spearman


def evaluation_method(n_episodes: int, held_out: bool, *, fqe: bool) -> str:
    """What the evaluation did, in words, from what it was given."""
    data = (
        f"Scores use {n_episodes} held-out episodes the model never trained on."
        if held_out
        else "There were too few episodes to hold any out, so scores use the training "
        "episodes and are optimistic."
    )
    per_pair = (
        "The dynamic model's checks, per recorded pair: its"
        if fqe
        else "Per recorded pair: the model's"
    )
    lead = (
        [
            "The recommended pair is the recorded pair whose value of being held for the "
            "whole episode (fitted Q evaluation, see evaluation.fqe) is highest."
        ]
        if fqe
        else []
    )
    sentences = [
        *lead,
        "Offline evaluation only: no new sessions were run.",
        data,
        "TD error: mean squared difference between Q_total(s, a) and r + gamma * max "
        "Q_total(s'), lower is more self-consistent.",
        "Average value: mean of max_a Q_total(s, a) over the episodes' states.",
        f"{per_pair} predicted reward (1 - gamma) * Q_total(s, pair) against the mean reward "
        "observed in those episodes.",
        "These checks show whether the model fits the recorded pairs; a recommended pair that "
        "was never recorded cannot be validated from this data (its value is an interpolation "
        "of the Q-function), and a dynamic threshold changes the states that follow it, which "
        "recorded data cannot show.",
        "Only a session at the recommended thresholds can confirm it.",
    ]
    return " ".join(sentences)


@dataclass
class Batch:
    """A fixed batch of transitions for the convergence watch and the evaluation."""

    states: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor  # team reward [n]
    next_states: torch.Tensor
    held_out: bool

    @classmethod
    def of(
        cls,
        ts: TransitionSet,
        positions: np.ndarray,
        held_out: bool,
        max_rows: int,
        rng: np.random.Generator,
    ) -> Batch:
        rows = np.flatnonzero(np.isin(ts.episode_index, positions))
        if len(rows) > max_rows:
            rows = np.sort(rng.choice(rows, max_rows, replace=False))
        return cls(
            torch.from_numpy(ts.states[rows]),
            torch.from_numpy(ts.actions[rows]),
            torch.from_numpy(ts.rewards[rows].sum(-1)),
            torch.from_numpy(ts.next_states[rows]),
            held_out,
        )


def bellman_check(config: MQFConfig, net: MQFNet, batch: Batch, *, hold: bool) -> dict[str, float]:
    """TD error ``mean (Q(s, a) - r - gamma V(s'))^2`` and mean ``Q(s, a)`` on a batch, one set of weights.

    ``hold=True``: ``V(s') = Q(s', a)`` (fitted Q evaluation); ``False``:
    ``V(s') = max_a' Q(s', a')`` (MQF, the exact greedy action).
    """
    r = config.replicates
    with torch.no_grad():
        s = batch.states[None].expand(r, *batch.states.shape)
        s2 = batch.next_states[None].expand(r, *batch.next_states.shape)
        a = batch.actions[None].expand(r, *batch.actions.shape)
        q = net(s, a)
        v2 = net(s2, a) if hold else net.greedy_value(s2)
        y = batch.rewards[None] + config.gamma * v2
        td = ((q - y) ** 2).mean()
    return {"td_error": float(td), "value_mean": float(q.mean())}


def _discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.zeros_like(rewards)
    acc = 0.0
    for i in range(len(rewards) - 1, -1, -1):
        acc = rewards[i] + gamma * acc
        out[i] = acc
    return out


def offline_evaluation(
    config: MQFConfig,
    net: MQFNet,
    ts: TransitionSet,
    positions: np.ndarray,
    held_out: bool,
    *,
    fqe: bool = False,
) -> dict[str, Any]:
    """d3rlpy-style evaluators on the transitions of ``positions`` (episode positions);
    ``fqe``: the recommendation came from fitted Q evaluation (the ``method`` prose says so)."""
    sub = ts.subset(positions)
    method = evaluation_method(len(positions), held_out, fqe=fqe)
    if len(sub) == 0:
        return {
            "held_out": held_out,
            "n_episodes": int(len(positions)),
            "n_transitions": 0,
            "td_error": None,
            "average_value": None,
            "per_pair": [],
            "rank_correlation": None,
            "method": method,
        }
    r = config.replicates
    gamma = config.gamma
    with torch.no_grad():
        s = torch.from_numpy(sub.states)[None].expand(r, *sub.states.shape)
        s2 = torch.from_numpy(sub.next_states)[None].expand(r, *sub.next_states.shape)
        a = torch.from_numpy(sub.actions)[None].expand(r, *sub.actions.shape)
        q_data, _, coeffs = net.evaluate(s, a)  # [R, n]
        v_greedy = net.greedy_value(s, coeffs)
        v2 = net.greedy_value(s2)
        y = torch.from_numpy(sub.rewards).sum(-1)[None] + gamma * v2
        td = ((q_data - y) ** 2).mean(-1)  # per replicate
    q_mean = q_data.mean(0).double().numpy()
    team_r = sub.rewards.sum(-1).astype(np.float64)
    per_pair = []
    pairs: dict[tuple[float, float], list[int]] = {}
    for pos in np.unique(sub.episode_index):
        pairs.setdefault(ts.episodes[int(pos)].pair, []).append(int(pos))
    for pair in sorted(pairs):
        mask = np.isin(sub.episode_index, pairs[pair])
        rets = np.concatenate(
            [_discounted_returns(team_r[sub.episode_index == p], gamma) for p in pairs[pair]]
        )
        per_pair.append(
            {
                "biceps_threshold": float(pair[0]),
                "triceps_threshold": float(pair[1]),
                "n_episodes": len(pairs[pair]),
                "predicted_q": float(q_mean[mask].mean()),
                "predicted_mean_reward": float((1 - gamma) * q_mean[mask].mean()),
                "observed_mean_reward": float(team_r[mask].mean()),
                "observed_discounted_return": float(rets.mean()),
            }
        )
    rank = spearman(
        np.array([p["predicted_q"] for p in per_pair]),
        np.array([p["observed_mean_reward"] for p in per_pair]),
    )
    return {
        "held_out": held_out,
        "n_episodes": int(len(positions)),
        "n_transitions": int(len(sub)),
        "td_error": float(td.mean()),
        "td_error_per_replicate": [float(x) for x in td],
        "average_value": float(v_greedy.mean()),
        "average_value_data_actions": float(q_data.mean()),
        "per_pair": per_pair,
        "rank_correlation": rank,
        "rank_correlation_definition": "Spearman correlation across recorded pairs of predicted Q vs observed mean reward",
        "method": method,
    }
