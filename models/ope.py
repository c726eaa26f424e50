"""Off-policy value of threshold policies that change with time in the task, with intervals.

The paper's open problem ("evaluating [dynamic policies] and comparing them to static
threshold settings presents a significant challenge"): a recording holds each pair
fixed for a whole episode, so a policy that changes the pair visits states no episode
recorded.  This estimator values the policies the recordings *can* speak for: those
whose held pair at every moment of the task is a recorded pair (a fixed pair, or a
schedule that moves from one recorded pair to another in the device's steps,
``models.guard``), by **stitching** time bins:

    x[e, k]  = mean clinical team reward of episode e's transitions whose source sample
               lies in bin k = [k * bin_s, (k + 1) * bin_s) of its elapsed time
    V(pi)    = 1/K * sum_k  mean over the episodes recorded at pi's pair in bin k of x[e, k]

``bin_s`` is the device's dwell (2 s, ``models.policy``): the pair changes at most once a
bin.  ``K`` is the number of whole bins of the shortest episode (later samples are left
out, so every bin has every episode).  A fixed pair's value is then the mean of its
episodes' bin-averaged rewards, the clinical score of ``models.rewards`` (``clinical``).

Interval: grouping the bins by pair, ``V = sum_p mean_{e in D_p} y_e`` with ``y_e = 1/K
sum_{k: pi(k) = p} x[e, k]``: a sum of independent means (distinct episodes), so
``Var V = sum_p s_p^2 / n_p`` and the 95% interval is ``V +- t_0.975(df) * sqrt(Var)``
with the Welch-Satterthwaite ``df``.  The gain of a policy over holding pair ``h`` is
the same sum with ``y_e = 1/K sum_k x[e, k] ([pi(k) = p] - [p = h])``, so shared
episodes cancel.  ``n_effective`` is Kish's ``(sum_p w_p)^2 / sum_p w_p^2 / n_p`` with
``w_p`` the share of bins at pair ``p``: the episode count for a fixed pair.

What it assumes (ADR 0027, with the measured coverage): the reward in bin k under the
policy is that of an episode held at the policy's pair of bin k from the start; the
user's state carried over from earlier bins (fatigue, tone already raised) is that of
the recorded pair's episodes, not the policy's.  ``models.simulator`` measures the bias
this leaves (``bench/bench_guard.py``).

The same stitching values a policy on the objective the card ranks by
(``objective_table``: each 10 s window of an episode scored by ``models.objective``
from its outcomes), which the guard also asks (``models.guard``).

Pure numpy; nothing here imports ``backend`` or ``torch``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from models.data import episode_samples
from models.episode import Episode
from models.episode_outcomes import compute, window
from models.objective import Objective
from models.policy import DEFAULT_MAX_STEP, DEFAULT_MIN_DWELL_S, hold_thresholds
from models.rewards import RewardSpec
from models.stats import t975

#: Width of a time bin (s): the device's dwell, so a held pair changes at most once a bin.
BIN_S = DEFAULT_MIN_DWELL_S
#: Width of the windows ``objective_table`` scores (s): long enough to hold whole movements
#: (the objective's metrics are per movement and per minute), and the guard's switch
#: times (``models.guard.SWITCH_TIMES_S``) are multiples of it.
WINDOW_S = 10.0

Pair = tuple[float, float]


class OPEError(ValueError):
    """Data or a policy the estimator cannot value; the message says what is missing."""


@dataclass(frozen=True)
class Estimate:
    """A value (or gain) with its 95% interval and the episodes behind it."""

    mean: float
    ci_low: float
    ci_high: float
    n_effective: float

    def as_dict(self) -> dict[str, float]:
        return {
            "mean": self.mean,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "n_effective": self.n_effective,
        }


@dataclass(frozen=True)
class PhaseTable:
    """``x[e, k]`` of a task's episodes (module doc), their pairs and stored ids."""

    bin_s: float
    values: np.ndarray  # [E, K]
    pairs: tuple[Pair, ...]
    ids: tuple[int | str | None, ...]

    @property
    def bins(self) -> int:
        return int(self.values.shape[1])

    def rows(self, pair: Pair) -> np.ndarray:
        return np.array([i for i, p in enumerate(self.pairs) if p == pair], dtype=np.int64)

    def recorded(self) -> list[Pair]:
        return sorted(set(self.pairs))

    def subset(self, rows: np.ndarray) -> PhaseTable:
        r = [int(i) for i in rows]
        return PhaseTable(
            self.bin_s,
            self.values[r],
            tuple(self.pairs[i] for i in r),
            tuple(self.ids[i] for i in r),
        )


def team_rewards(ep: Episode, spec: RewardSpec, k: int = 1) -> np.ndarray:
    """The team reward of each transition ``s_i -> s_{i+k}`` of one episode (``[n - k]``)."""
    src = np.arange(0, len(ep) - k)
    r_b, r_t = spec.agent_rewards(
        episode_samples(ep, src),
        ep.biceps_threshold,
        ep.triceps_threshold,
        episode_samples(ep, src + k),
    )
    return np.asarray(r_b + r_t, dtype=np.float64)


def bin_means(ep: Episode, rewards: np.ndarray, bin_s: float, bins: int) -> np.ndarray:
    """Mean of ``rewards`` (one per source sample) per time bin of the episode, ``[bins]``."""
    elapsed = ep.time_s[: len(rewards)] - ep.time_s[0]
    k = np.floor(elapsed / bin_s).astype(np.int64)
    keep = k < bins
    sums = np.bincount(k[keep], weights=rewards[keep], minlength=bins)
    counts = np.bincount(k[keep], minlength=bins)
    if np.any(counts == 0):
        raise OPEError(f"episode {ep.index} has a {bin_s:g} s bin without samples")
    return sums / counts


def _valued(episodes: Sequence[Episode], bin_s: float) -> tuple[list[Episode], int]:
    """The episodes a table holds (two samples or more) and its bins: the shortest one's
    whole ``bin_s`` bins, at least one."""
    eps = [e for e in episodes if len(e) > 1]
    if not eps:
        raise OPEError("no episode with two samples or more to value policies on")
    shortest = min(float(e.time_s[-1] - e.time_s[0]) for e in eps)
    bins = int(math.floor(shortest / bin_s + 1e-9))
    if bins < 1:
        raise OPEError(
            f"the shortest episode lasts {shortest:.1f} s, less than one {bin_s:g} s bin"
        )
    return eps, bins


def phase_table(episodes: Sequence[Episode], spec: RewardSpec, bin_s: float = BIN_S) -> PhaseTable:
    """The table of one task's episodes (module doc); at least one whole bin each."""
    eps, bins = _valued(episodes, bin_s)
    values = np.stack([bin_means(e, team_rewards(e, spec), bin_s, bins) for e in eps])
    return PhaseTable(bin_s, values, tuple(e.pair for e in eps), tuple(e.id for e in eps))


def objective_table(
    episodes: Sequence[Episode],
    objective: Objective,
    window_s: float = WINDOW_S,
    bin_s: float = BIN_S,
) -> PhaseTable:
    """The table of one task's episodes on the objective the card ranks by.

    ``x[e, k]`` is the objective's score (``models.objective``) of the outcomes of the
    ``window_s`` window of episode ``e`` that holds bin ``k`` (``models.episode_outcomes``:
    the same metrics as the episode's, on that stretch alone), repeated over the window's
    bins: so ``estimate`` values a policy on it with the same bins, pairs and rows as
    ``phase_table`` of the same episodes, a pair's share of a window counting for that
    share of the window's score.  The bins are ``phase_table``'s (the shortest episode's
    whole bins); the last window ends with the episode and may be shorter.  Ratings are
    per episode, not per window: they do not enter.
    """
    per = round(window_s / bin_s)
    if per < 1 or abs(per * bin_s - window_s) > 1e-9:
        raise ValueError(f"window_s ({window_s:g}) must be a whole number of {bin_s:g} s bins")
    eps, bins = _valued(episodes, bin_s)  # phase_table's episodes and bins
    windows = -(-bins // per)  # the last window may be shorter: it ends with the episode
    parts = [window(e, j * window_s, (j + 1) * window_s) for e in eps for j in range(windows)]
    short = next((p for p in parts if len(p) < 2), None)
    if short is not None:
        raise OPEError(f"episode {short.label} has a {window_s:g} s window without two samples")
    scores = objective.scores([o.metrics for o in compute(parts)]).reshape(len(eps), windows)
    return PhaseTable(
        bin_s,
        np.repeat(scores, per, axis=1)[:, :bins],
        tuple(e.pair for e in eps),
        tuple(e.id for e in eps),
    )


def schedule_pairs(
    start: Pair,
    end: Pair,
    switch_s: float,
    bins: int,
    bin_s: float = BIN_S,
    max_step: float | None = DEFAULT_MAX_STEP,
) -> list[Pair]:
    """The pair held in each bin by a policy that answers ``start`` before ``switch_s``
    and ``end`` from then on, held by the device's dwell (one bin) and step limits."""
    t = np.arange(bins) * bin_s
    raw = np.where((t < switch_s)[:, None], np.array(start)[None], np.array(end)[None])
    held = hold_thresholds(
        raw, dt_s=bin_s, min_dwell_s=bin_s, max_step=max_step, trained_range=None
    )
    return [(float(b), float(th)) for b, th in held]


def _weights(
    table: PhaseTable, sequence: Sequence[Pair], held: Pair | None
) -> dict[Pair, np.ndarray]:
    """Per pair, the bin weights ``w[k]`` of ``y_e = sum_k w[k] x[e, k]`` (module doc)."""
    if len(sequence) != table.bins:
        raise OPEError(f"the policy gives {len(sequence)} bins, the table has {table.bins}")
    w: dict[Pair, np.ndarray] = {}
    for k, p in enumerate(sequence):
        w.setdefault((float(p[0]), float(p[1])), np.zeros(table.bins))[k] += 1.0 / table.bins
    if held is not None:
        w.setdefault(held, np.zeros(table.bins))[:] -= 1.0 / table.bins
    return {p: v for p, v in w.items() if np.any(v != 0.0)}


def estimate(table: PhaseTable, sequence: Sequence[Pair], held: Pair | None = None) -> Estimate:
    """The value of the policy holding ``sequence[k]`` in bin k (``held`` given: its gain
    over holding that pair), with the Welch 95% interval (module doc).

    Every pair the policy holds needs two episodes or more in ``table``.
    """
    w = _weights(table, sequence, held)
    if not w:  # the policy is the held pair: no gain, known exactly
        n = float(len(table.rows(held))) if held is not None else 0.0
        return Estimate(0.0, 0.0, 0.0, n)
    mean, var, df_den, kish_w, kish_den = 0.0, 0.0, 0.0, 0.0, 0.0
    share = {p: float(np.abs(v).sum()) for p, v in w.items()}
    for p, wk in w.items():
        rows = table.rows(p)
        n = len(rows)
        if n < 2:
            raise OPEError(
                f"biceps {p[0]:g} / triceps {p[1]:g} has {n} episode(s): two or more are "
                "needed to value a policy that holds it"
            )
        y = table.values[rows] @ wk
        v = float(y.var(ddof=1)) / n
        mean += float(y.mean())
        var += v
        df_den += v * v / (n - 1)
        kish_w += share[p]
        kish_den += share[p] ** 2 / n
    sd = math.sqrt(var)
    df = max(1, int(var * var / df_den)) if df_den > 0 else 1
    half = t975(df) * sd
    return Estimate(mean, mean - half, mean + half, kish_w**2 / kish_den)


__all__ = [
    "BIN_S",
    "Estimate",
    "OPEError",
    "PhaseTable",
    "WINDOW_S",
    "bin_means",
    "estimate",
    "objective_table",
    "phase_table",
    "schedule_pairs",
    "team_rewards",
]
