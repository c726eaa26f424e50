"""What to record next, and when to stop (spec: docs/design/outcomes.md, "Proposals").

``propose(pairs, scores, bounds, count, seed)`` takes the same plain arrays as
``models.surrogate`` (recorded pairs ``[n, 2]``, per-episode scores ``[n]``,
higher is better, integer bounds) and answers ``Proposals``:

* a space-filling start: the first ``START_PAIRS`` distinct integer pairs of a
  scrambled Sobol sequence over the bounds (seeded); with no episodes the first
  ``count`` of it, and until that many distinct pairs are recorded the start's
  pairs not recorded yet come first in every batch (with the same seed, a
  session of small rounds finishes the same start);
* the rest of the batch chosen by BoTorch's ``qLogNoisyExpectedImprovement`` on the
  pair surrogate, over every integer pair inside the bounds
  (``optimize_acqf_discrete``: greedy sequential conditioning, no pair twice in
  one batch; recorded pairs stay eligible, since repeating one can be the most
  useful thing to record);
* ``expected_improvement`` of each proposed pair on its own:
  ``E[max(f(pair) - f(best so far), 0)]`` from joint posterior samples, in
  score units: how much better than the pair recommended now it is expected
  to be (not BoTorch's noisy EI, whose reference, the best of the recorded
  pairs in each sample, is inflated by their uncertainty and would stop a
  session while it is still unsure);
* ``best_so_far``: the recommendation of ``models.surrogate.assess`` on the
  same fitted surrogate (one estimator for both questions);
* ``stop`` when the recommended pair is within ``delta`` of the best with
  probability >= ``STOP_CONFIDENCE``, or when stopping now is expected to cost
  less than ``STOP_REGRET`` in normalised regret: ``expected_regret`` =
  ``E[max_c f(c) - f(best)] / E[max_c f(c) - median_c f(c)]`` over joint
  posterior samples of every candidate pair (the assessment's lattice and the
  proposals): the expected gap to the best pair (``max_expected_improvement``,
  which bounds every single pair's expected improvement) in units of the
  expected difference between the best and a middling pair, the yardstick the
  validation harness scores regret in.  The design's "no proposal is expected
  to improve by delta" with ``delta`` = 0.05 x (best - median) is this rule at
  0.05; ``STOP_REGRET`` = 0.1 was chosen on the training population
  (``docs/benchmarks.md``, "Adaptive design").  Unlike a fixed tolerance in
  score units it scales with how much the pairs differ for this patient, so a
  patient whose pairs all score alike is not stopped early for it.

Deterministic for a given seed.  BoTorch is imported inside ``propose``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from models.surrogate import (
    DEFAULT_SAMPLES,
    DTYPE,
    Assessment,
    Bounds,
    Interval,
    PairSurrogate,
    assess,
    check_data,
    fit_surrogate,
)

MAX_COUNT = 10
START_PAIRS = 8  # distinct pairs of the space-filling start (chosen on the training population)
START_WHY = (
    "space-filling start: the first pairs spread evenly over the allowed thresholds, "
    "before the surrogate chooses"
)
STOP_REGRET = 0.1  # stop when stopping now is expected to cost less (normalised regret)
STOP_CONFIDENCE = 0.9
MC_SAMPLES = 128  # quasi-Monte Carlo samples of the acquisition
SCREEN = 256  # choices, best single-pair EI first, searched for the batch
MAX_BATCH = 1024  # choices evaluated at once (bounds memory)


@dataclass(frozen=True)
class Proposal:
    biceps_threshold: int
    triceps_threshold: int
    why: str
    expected_improvement: float | None  # score units; None before any episode


@dataclass(frozen=True)
class BestSoFar:
    biceps_threshold: int
    triceps_threshold: int
    score: Interval


@dataclass(frozen=True)
class Proposals:
    proposals: list[Proposal]
    best_so_far: BestSoFar | None
    stop: bool
    stop_reason: str
    method: str  # "space-filling start" | "qLogNEI"
    n_episodes: int
    delta: float | None
    confidence: float | None  # of best_so_far (the assessment's confidence)
    max_expected_improvement: float | None  # E[best of all candidates - best so far]
    expected_regret: float | None  # max_expected_improvement / E[best - median]
    bounds: Bounds
    seed: int
    assessment: Assessment | None  # the full uncertainty behind best_so_far

    def as_dict(self, *, with_assessment: bool = False) -> dict[str, Any]:
        out = asdict(self)
        out["bounds"] = self.bounds.as_dict()
        if not with_assessment:
            out.pop("assessment")
        return out


def _check_count(count: Any) -> int:
    if isinstance(count, bool) or not isinstance(count, int | np.integer):
        raise ValueError(f"count must be an integer 1..{MAX_COUNT}, got {count!r}")
    if not 1 <= int(count) <= MAX_COUNT:
        raise ValueError(f"count must be 1..{MAX_COUNT}, got {count}")
    return int(count)


def space_filling(bounds: Bounds, count: int, seed: int) -> np.ndarray:
    """``count`` distinct integer pairs from a scrambled Sobol sequence over the bounds: ``[count, 2]``."""
    lo = np.array([bounds.biceps[0], bounds.triceps[0]])
    width = np.array([bounds.biceps[1], bounds.triceps[1]]) - lo + 1
    total = int(width[0] * width[1])
    count = min(count, total)
    engine = torch.quasirandom.SobolEngine(2, scramble=True, seed=int(seed))
    out: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    while len(out) < count:
        u = engine.draw(64, dtype=DTYPE).numpy()
        for row in np.minimum(np.floor(u * width), width - 1).astype(int) + lo:
            pt = (int(row[0]), int(row[1]))
            if pt not in seen:
                seen.add(pt)
                out.append(pt)
                if len(out) == count:
                    break
    return np.array(out, dtype=float)


def propose(
    pairs: Any,
    scores: Any,
    bounds: Any,
    count: int = 4,
    seed: int = 0,
    *,
    min_delta: float = 0.0,
    n_samples: int = DEFAULT_SAMPLES,
    surrogate: PairSurrogate | None = None,
    assessment: Assessment | None = None,
) -> Proposals:
    """The next ``count`` distinct integer pairs to record, the best so far and whether to stop.

    ``min_delta`` is passed to ``assess`` (see there); ``n_samples`` is the
    number of joint posterior samples behind ``best_so_far`` and the stop rule.
    ``surrogate`` and ``assessment`` (together): the caller's surrogate fitted to
    these episodes and its assessment, used instead of fitting here, so that
    ``best_so_far`` is the caller's recommendation (the backend's one
    estimator); its fit box may be wider than ``bounds`` to hold every recorded
    pair, while the proposals stay inside ``bounds``.
    """
    bnd = Bounds.parse(bounds)
    count = _check_count(count)
    if (surrogate is None) != (assessment is None):
        raise ValueError("give surrogate and assessment together, or neither")
    p, s = check_data(pairs, scores, bnd if surrogate is None else surrogate.bounds)
    if surrogate is not None and surrogate.n_episodes != len(s):
        raise ValueError(
            f"the surrogate was fitted to {surrogate.n_episodes} episodes, not these {len(s)}"
        )
    seed = int(seed)
    if len(s) == 0:
        start = space_filling(bnd, count, seed)
        props = [
            Proposal(
                int(b),
                int(t),
                START_WHY,
                None,
            )
            for b, t in start
        ]
        return Proposals(
            proposals=props,
            best_so_far=None,
            stop=False,
            stop_reason="no episodes recorded yet",
            method="space-filling start",
            n_episodes=0,
            delta=None,
            confidence=None,
            max_expected_improvement=None,
            expected_regret=None,
            bounds=bnd,
            seed=seed,
            assessment=None,
        )
    if surrogate is None or assessment is None:
        surrogate = fit_surrogate(p, s, bnd)
        assessment = assess(surrogate, min_delta=min_delta, n_samples=n_samples, seed=seed)
    start_left = _start_left(bnd, seed, p)
    taken = start_left[:count]
    choices = bnd.integer_grid(1)
    if len(taken):
        keep = ~(choices[:, None, :] == taken[None, :, :]).all(axis=2).any(axis=1)
        choices = choices[keep]
    rest = count - len(taken)
    chosen = taken if rest == 0 else np.vstack([taken, _acquire(surrogate, choices, rest, seed)])
    n_start = len(taken)
    rec = assessment.recommended
    best_mean = assessment.score.mean
    mean, sd = surrogate.posterior(chosen)
    counts = surrogate.episodes_at(chosen)
    ei_all = improvement_over(surrogate, chosen, rec, n_samples, seed)
    props = [
        Proposal(
            int(b),
            int(t),
            (START_WHY + f"; expected improvement {ei_all[i]:.3g}")
            if i < n_start
            else _why(
                (int(b), int(t)), rec, mean[i], sd[i], int(counts[i]), best_mean, float(ei_all[i])
            ),
            float(ei_all[i]),
        )
        for i, (b, t) in enumerate(chosen)
    ]
    # what stopping now may cost: the expected gap between the best of every candidate pair
    # (the assessment's and the proposals) and the pair recommended now
    others = np.vstack(
        [[[e.biceps_threshold, e.triceps_threshold] for e in assessment.pairs], chosen]
    )
    f = surrogate.sample(np.vstack([others, [rec]]), n_samples=n_samples, seed=seed)
    max_ei = float(np.maximum(f[:, :-1].max(axis=1) - f[:, -1], 0.0).mean())
    spread = float((f[:, :-1].max(axis=1) - np.median(f[:, :-1], axis=1)).mean())
    expected_regret = max_ei / spread if spread > 0 else 0.0
    delta = assessment.delta
    if assessment.confidence >= STOP_CONFIDENCE:
        stop = True
        reason = (
            f"the best pair ({rec[0]}, {rec[1]}) is within {delta:.3g} of the best with "
            f"probability {assessment.confidence:.0%} (>= {STOP_CONFIDENCE:.0%}): more "
            "recording is unlikely to change the answer"
        )
    elif expected_regret < STOP_REGRET:
        stop = True
        reason = (
            f"stopping now is expected to cost {expected_regret:.0%} of the difference between "
            f"the best pair and a middling one (stop below {STOP_REGRET:.0%}): recording more "
            f"is unlikely to find a clearly better pair than ({rec[0]}, {rec[1]})"
        )
    else:
        stop = False
        reason = (
            f"keep recording: stopping now is expected to cost {expected_regret:.0%} of the "
            f"difference between the best pair and a middling one (stop below "
            f"{STOP_REGRET:.0%}), and the best pair is within {delta:.3g} of the best with "
            f"probability {assessment.confidence:.0%} (stop at {STOP_CONFIDENCE:.0%})"
        )
    return Proposals(
        proposals=props,
        best_so_far=BestSoFar(rec[0], rec[1], assessment.score),
        stop=stop,
        stop_reason=reason,
        method="qLogNEI" if n_start < len(chosen) else "space-filling start",
        n_episodes=surrogate.n_episodes,
        delta=float(delta),
        confidence=float(assessment.confidence),
        max_expected_improvement=max_ei,
        expected_regret=expected_regret,
        bounds=bnd,
        seed=seed,
        assessment=assessment,
    )


def _start_left(bounds: Bounds, seed: int, recorded: np.ndarray) -> np.ndarray:
    """The start design's pairs not recorded yet: ``[k, 2]`` (empty once the start is done).

    The start is the first ``START_PAIRS`` points of ``space_filling(bounds, ..., seed)``;
    it is done once as many distinct pairs as that are recorded, whichever they are.
    """
    done = {(float(a), float(b)) for a, b in np.asarray(recorded, dtype=float).reshape(-1, 2)}
    if len(done) >= START_PAIRS:
        return np.zeros((0, 2))
    start = space_filling(bounds, START_PAIRS, seed)
    left = [row for row in start if (float(row[0]), float(row[1])) not in done]
    return np.array(left, dtype=float).reshape(-1, 2)


def _acquire(surrogate: PairSurrogate, choices: np.ndarray, count: int, seed: int) -> np.ndarray:
    """The batch: ``qLogNoisyExpectedImprovement`` over ``choices``, greedy (``optimize_acqf_discrete``).

    Every choice first gets its own (q = 1) qLogNEI; the ``SCREEN`` best of
    them go to ``optimize_acqf_discrete``, whose greedy sequential conditioning
    picks a batch that does not pile up on one spot.  The screen keeps the
    answer inside the time budget on a 56 x 56 integer box.
    """
    import warnings

    from botorch.acquisition import qLogNoisyExpectedImprovement
    from botorch.optim import optimize_acqf_discrete
    from botorch.sampling import SobolQMCNormalSampler

    model = surrogate.model
    x_base = torch.as_tensor(surrogate.bounds.normalise(surrogate.inputs), dtype=DTYPE)
    x_choices = torch.as_tensor(surrogate.bounds.normalise(choices), dtype=DTYPE)
    q = min(count, len(choices))
    with torch.random.fork_rng(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*not p.d.*")
        torch.manual_seed(seed)  # baseline pruning draws its own samples
        acq = qLogNoisyExpectedImprovement(
            model,
            X_baseline=x_base,
            sampler=SobolQMCNormalSampler(sample_shape=torch.Size([MC_SAMPLES]), seed=seed),
            prune_baseline=True,
        )
        with torch.no_grad():
            single = torch.cat(
                [
                    acq(x_choices[i : i + MAX_BATCH, None, :])
                    for i in range(0, len(choices), MAX_BATCH)
                ]
            )
        screen = np.sort(np.argsort(-single.numpy(), kind="stable")[: max(SCREEN, q)])
        picked, _ = optimize_acqf_discrete(
            acq,
            q=q,
            choices=x_choices[torch.as_tensor(screen)],
            max_batch_size=MAX_BATCH,
            unique=True,
        )
    lo = surrogate.bounds.as_array()[:, 0]
    width = surrogate.bounds.as_array()[:, 1] - lo
    return np.rint(picked.numpy() * width + lo)


def improvement_over(
    surrogate: PairSurrogate, pairs: np.ndarray, best: tuple[int, int], n_samples: int, seed: int
) -> np.ndarray:
    """``E[max(f(pair) - f(best), 0)]`` per pair, from joint posterior samples (score units)."""
    pts = np.vstack([np.asarray(pairs, dtype=float), np.array([best], dtype=float)])
    f = surrogate.sample(pts, n_samples=n_samples, seed=seed)
    return np.maximum(f[:, :-1] - f[:, -1:], 0.0).mean(axis=0)


def _why(
    pair: tuple[int, int],
    best: tuple[int, int],
    mean: float,
    sd: float,
    episodes: int,
    best_mean: float,
    ei: float,
) -> str:
    recorded = (
        "never recorded"
        if episodes == 0
        else f"recorded {episodes} time" + ("s" if episodes != 1 else "")
    )
    if pair == best:
        return (
            f"the best so far ({recorded}): recording it again firms up its estimate "
            f"(predicted {mean:.3g} ± {sd:.2g})"
        )
    if mean >= best_mean:
        what = f"predicted at least as good as the best so far ({mean:.3g} against {best_mean:.3g})"
    elif math.isfinite(sd) and best_mean - mean < 2.0 * sd:
        what = (
            f"uncertain here (predicted {mean:.3g} ± {sd:.2g} against the best {best_mean:.3g}): "
            "it may turn out better"
        )
    else:
        what = f"unlikely to be better (predicted {mean:.3g} ± {sd:.2g}) but the least explored"
    return f"{recorded}; {what}; expected improvement {ei:.3g}"
