"""Choose the clinical objective's fixed reference scales and ``balanced`` weights.

Chosen on the *training* population only (``models.ground_truth.TRAINING_SEED``);
``--heldout`` also prints the held-out one's figures (``HELDOUT_SEED``), never used to
choose; the reported figures come from ``exotune validate`` on the held-out
populations (202, 303).  Writes ``models/objective_defaults.json`` with ``--write``.

    .venv/bin/python bench/choose_objective.py --profiles 16 --episodes 4 [--write]

The shipped weights (ADR 0030): ``--profiles 48 --episodes 4 --metrics
effort_mean,path_per_min,low_drive_motion,unintended_motion,effort_without_motion,excursion_per_min
--linear effort_mean,path_per_min,low_drive_motion --write``; ``--linear`` names the metrics
standardised on their own scale (written as ``linear_scale``), the rest on ``log(1 + m)``.
The reward's own weights (``clinical_reward``) are kept as they are.

The recordings carry the simulator's lab annotations (``annotate=True``): the
``balanced`` weights are fitted on them as logs without sensors give them
(``without_sensors``), then the weights of the sensor measures
(``models.objective.SENSOR_METRICS``) are chosen on the annotated recordings
(``fit_sensor_weights``) and stored as ``sensor_weights``.

Per simulated patient and task it records the paper's 20..50 grid with
``--episodes`` episodes a pair, computes the outcome metrics of every episode,
and scores a candidate weight vector by the normalised regret (ground truth,
``models.ground_truth``) of the pair with the best mean episode score.  The search
is a seeded random search over the simplex followed by coordinate refinement.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models import objective as obj  # noqa: E402
from models.ground_truth import HELDOUT_SEED, TRAINING_SEED, TrueValues, regret  # noqa: E402
from models.outcomes import METRIC_NAMES, outcomes_many  # noqa: E402
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402

TASKS = ("vertical", "horizontal")
DATA_SEED_OFFSET = 10_000
#: Metrics the search may weight: not the sensor measures, which only some logs carry
#: (their weights are chosen apart, ``fit_sensor_weights``, on annotated recordings).
SEARCH_METRICS = [m for m in METRIC_NAMES if m not in obj.SENSOR_METRICS]
#: Candidate sensor weights (relative to the objective's own, which sum to 1).
SENSOR_GRID = (0.0, 0.25, 0.5, 1.0, 2.0)


def record_population(seed: int, n: int, episodes: int, duration_s: float) -> list[dict]:
    """Per (profile, task): the grid, each episode's pair and metrics, and the truth."""
    grid = paper_grid()
    cases = []
    for prof in sample_population(n, seed):
        for task in TASKS:
            eps = simulate_episodes(
                task,
                grid,
                profile=prof,
                episodes_per_pair=episodes,
                duration_s=duration_s,
                seed=seed + DATA_SEED_OFFSET,
                annotate=True,
            )
            lengths = [len(e.time_s) for e in eps]
            starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])

            def cat(get, eps=eps):
                return np.concatenate([get(e) for e in eps])

            outs = outcomes_many(
                cat(lambda e: e.time_s),
                cat(lambda e: e.angle_deg),
                cat(lambda e: e.biceps_effort),
                cat(lambda e: e.triceps_effort),
                starts,
                np.nan_to_num(cat(lambda e: e.channels["fighting"])) > 0.5,
                np.stack([cat(lambda e, c=c: e.channels[c]) for c in ("daq_0", "daq_1")]),
            )
            truth = TrueValues(prof, task)
            truth.of(grid)
            cases.append(
                {
                    "profile": prof.name,
                    "task": task,
                    "pairs": np.array([(e.biceps_threshold, e.triceps_threshold) for e in eps]),
                    "metrics": [o.metrics for o in outs],
                    "truth": truth,
                    "grid": grid,
                }
            )
    return cases


#: Metrics standardised on their own scale instead of ``log(1 + m)`` (``--linear``; the
#: shipped ``obj.linear_scale()`` unless given).
LINEAR: set[str] = set(obj.linear_scale())


def fit_reference(cases: list[dict]) -> dict[str, dict[str, float]]:
    """Median and robust spread (IQR / 1.349; the standard deviation where the IQR collapses,
    as for a metric that is zero in most episodes; at least a tenth of the median) of
    each metric on the scale the objective standardises it on (``obj.transformed``)."""
    ref = {}
    for name in METRIC_NAMES:
        vals = np.array(
            [
                obj.transformed(name, m[name], frozenset(LINEAR))
                for c in cases
                for m in c["metrics"]
                if m.get(name) is not None
            ],
            float,
        )
        if vals.size < 10:
            continue
        q1, med, q3 = np.percentile(vals, [25, 50, 75])
        spread = (q3 - q1) / 1.349
        if spread < 1e-3:  # zero-inflated (e.g. no unintended motion in most episodes)
            spread = float(np.std(vals))
        scale = max(spread, 0.1 * abs(med), 1e-6)
        ref[name] = {"centre": float(med), "scale": float(scale)}
    return ref


def case_regret(objective: obj.Objective, case: dict) -> float:
    scores = objective.scores(case["metrics"])
    pairs = case["pairs"]
    keys = [tuple(p) for p in pairs]
    means: dict[tuple, list[float]] = {}
    for k, s in zip(keys, scores, strict=True):
        means.setdefault(k, []).append(float(s))
    best = max(means, key=lambda k: np.mean(means[k]))
    return regret(case["truth"], case["grid"], best)


def without_sensors(cases: list[dict]) -> list[dict]:
    """The cases as logs without annotations or pressure sensors would give them."""
    drop = set(obj.SENSOR_METRICS)
    return [
        {
            **c,
            "metrics": [
                {k: (None if k in drop else v) for k, v in m.items()} for m in c["metrics"]
            ],
        }
        for c in cases
    ]


def evaluate(
    weights: dict[str, float], ref: dict, cases: list[dict], sensors: dict[str, float] | None = None
) -> tuple[float, float]:
    o = obj.Objective(
        "candidate",
        {k: v for k, v in weights.items() if v > 0},
        0.0,
        ref,
        sensors or {},
        frozenset(LINEAR),
    )
    if not cases:
        return float("nan"), float("nan")
    rs = np.array([case_regret(o, c) for c in cases])
    return float(rs.mean()), float(rs.max())


def fit_sensor_weights(weights: dict[str, float], ref: dict, cases: list[dict]) -> dict[str, float]:
    """The sensor weights of ``SENSOR_GRID`` with the lowest mean (+ a quarter of the
    worst) regret on annotated ``cases``, the objective's own weights fixed."""
    best, best_w = None, {}
    for wf in SENSOR_GRID:
        for wi in SENSOR_GRID:
            cand = {k: v for k, v in zip(obj.SENSOR_METRICS, (wf, wi), strict=True) if v > 0}
            if any(k not in ref for k in cand):
                continue
            r = evaluate(weights, ref, cases, cand)
            if best is None or r[0] + 0.25 * r[1] < best - 1e-9:
                best, best_w = r[0] + 0.25 * r[1], cand
    return best_w


def pair_means(z: np.ndarray, pairs) -> tuple[list[tuple], np.ndarray]:
    """The distinct pairs (sorted) and the mean row of ``z`` (one row per episode) at each."""
    keys = [tuple(p) for p in pairs]
    uniq = sorted(set(keys))
    idx = {k: i for i, k in enumerate(uniq)}
    ki = np.array([idx[k] for k in keys])
    return uniq, np.stack([z[ki == i].mean(0) for i in range(len(uniq))])


def nnls_pair_weights(blocks: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Non-negative least squares of the true pair values on the pair-mean standardised
    metrics, over ``blocks`` of (pair means ``[pairs, metrics]``, true values ``[pairs]``),
    one per patient-task: both sides centred within the block and divided by its truth's
    span (best minus median), as regret is; weights normalised to sum to 1."""
    from scipy.optimize import nnls

    rows, target = [], []
    for zm, tv in blocks:
        span = max(tv.max() - np.median(tv), 1e-6)
        rows.append((zm - zm.mean(0)) / span)
        target.append((tv - tv.mean()) / span)
    w, _ = nnls(np.concatenate(rows), np.concatenate(target))
    if w.sum() <= 0:
        w = np.ones(rows[0].shape[1])
    return w / w.sum()


def fit_weights(ref: dict, cases: list[dict]) -> dict[str, float]:
    """Non-negative least squares of the true pair value on the pair-mean standardised
    metrics (sign applied, so every weight must be >= 0), within each patient-task
    (both sides centred per case: regret only compares pairs of one patient)."""
    names = [m for m in SEARCH_METRICS if m in ref]
    probe = obj.Objective("probe", dict.fromkeys(names, 1.0), 0.0, ref, {}, frozenset(LINEAR))
    blocks = []
    for c in cases:
        z = np.array([[probe.standardised(m)[n] or 0.0 for n in names] for m in c["metrics"]])
        uniq, zm = pair_means(z, c["pairs"])
        truth = c["truth"].of(uniq)
        blocks.append((zm, np.array([truth[k] for k in uniq])))
    w = nnls_pair_weights(blocks)
    kept = {n: round(float(v), 4) for n, v in zip(names, w, strict=True) if v >= 0.005}
    # the rounding's remainder on the largest weight: the shipped weights sum to exactly 1
    top = max(kept, key=kept.__getitem__)
    kept[top] = round(kept[top] + 1.0 - sum(kept.values()), 4)
    return kept


def evaluate_surrogate(
    weights: dict[str, float], ref: dict, cases: list[dict]
) -> tuple[float, float]:
    """Mean and worst regret of the product's choice: the pair surrogate over the scores."""
    from models.surrogate import assess, fit_surrogate

    o = obj.Objective(
        "candidate", {k: v for k, v in weights.items() if v > 0}, 0.0, ref, {}, frozenset(LINEAR)
    )
    rs = []
    for c in cases:
        a = assess(fit_surrogate(c["pairs"], o.scores(c["metrics"]), ((20, 50), (20, 50))))
        rs.append(regret(c["truth"], c["grid"], a.recommended))
    return float(np.mean(rs)), float(np.max(rs))


def search(ref: dict, cases: list[dict], n_random: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    names = [m for m in SEARCH_METRICS if m in ref]
    best_w: dict[str, float] = {m: 1.0 / len(names) for m in names}
    best = evaluate(best_w, ref, cases)
    for _ in range(n_random):
        w = rng.dirichlet(np.full(len(names), 0.5))
        cand = dict(zip(names, w.tolist(), strict=True))
        r = evaluate(cand, ref, cases)
        if (r[0] + 0.25 * r[1]) < (best[0] + 0.25 * best[1]):
            best_w, best = cand, r
    # coordinate refinement: scale one weight at a time
    for _ in range(2):
        for m in names:
            for f in (0.0, 0.5, 2.0):
                cand = dict(best_w)
                cand[m] = cand[m] * f if f else 0.0
                if sum(cand.values()) <= 0:
                    continue
                r = evaluate(cand, ref, cases)
                if (r[0] + 0.25 * r[1]) < (best[0] + 0.25 * best[1]) - 1e-9:
                    best_w, best = cand, r
    total = sum(best_w.values())
    return {k: round(v / total, 4) for k, v in best_w.items() if v / total >= 0.005}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument(
        "--random", type=int, default=0, help="also report a random search (comparison)"
    )
    ap.add_argument("--write", action="store_true")
    ap.add_argument(
        "--heldout",
        action="store_true",
        help="also print the held-out population's figures (never used to choose)",
    )
    ap.add_argument(
        "--metrics",
        default=",".join(SEARCH_METRICS),
        help="comma-separated metrics the fit may weight (default: all but fighting_share)",
    )
    ap.add_argument(
        "--linear",
        default=None,
        help="comma-separated metrics standardised on their own scale, not log(1 + m) "
        "(default: the shipped ones)",
    )
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    train = record_population(TRAINING_SEED, args.profiles, args.episodes, args.duration)
    held = (
        record_population(HELDOUT_SEED, args.profiles, args.episodes, args.duration)
        if args.heldout
        else []
    )
    print(f"recorded {len(train)} + {len(held)} patient-tasks in {time.perf_counter() - t0:.1f} s")
    if args.linear is not None:
        LINEAR.clear()
        LINEAR.update(m for m in args.linear.split(",") if m)
    ref = fit_reference(train)
    SEARCH_METRICS[:] = args.metrics.split(",")
    plain_train, plain_held = without_sensors(train), without_sensors(held)
    weights = fit_weights(ref, plain_train)
    print("balanced weights (nnls):", json.dumps(weights))
    sensors = fit_sensor_weights(weights, ref, train)
    print("sensor weights (annotated logs):", json.dumps(sensors))
    tr, ho = evaluate(weights, ref, train, sensors), evaluate(weights, ref, held, sensors)
    print(
        f"{'balanced + sensors':26s} train mean {tr[0]:.3f} worst {tr[1]:.3f} | held-out mean {ho[0]:.3f} worst {ho[1]:.3f}"
    )
    rows = {"balanced": weights, **{k: v for k, v in obj.presets().items() if k != "balanced"}}
    for name, w in rows.items():
        tr = evaluate(w, ref, plain_train)
        ho = evaluate(w, ref, plain_held)
        print(
            f"{name:26s} train mean {tr[0]:.3f} worst {tr[1]:.3f} | held-out mean {ho[0]:.3f} worst {ho[1]:.3f}"
        )
    if args.random:
        searched = search(ref, plain_train, args.random, seed=TRAINING_SEED)
        tr, ho = evaluate(searched, ref, plain_train), evaluate(searched, ref, plain_held)
        print(
            f"{'random search':26s} train mean {tr[0]:.3f} worst {tr[1]:.3f} | held-out mean {ho[0]:.3f} worst {ho[1]:.3f}"
        )
        print("  weights:", json.dumps(searched))
    if args.write:
        current = obj.defaults()
        current["reference"] = ref
        current["linear_scale"] = sorted(LINEAR)
        current["presets"]["balanced"] = weights
        current["sensor_weights"] = sensors
        current["chosen_on"] = {
            "training_seed": TRAINING_SEED,
            "heldout_seed": HELDOUT_SEED,
            "profiles": args.profiles,
            "episodes_per_pair": args.episodes,
            "duration_s": args.duration,
            "command": "bench/choose_objective.py " + " ".join(argv or sys.argv[1:]),
        }
        obj._DEFAULTS_FILE.write_text(json.dumps(current, indent=2) + "\n", encoding="utf-8")
        obj.defaults.cache_clear()
        print("wrote", obj._DEFAULTS_FILE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
