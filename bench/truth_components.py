"""What the simulator's true score is made of, pair by pair, and which measures follow it.

For patients of a population (those with a drifting sensor and, as many, those without),
both tasks, the paper grid recorded ``--episodes`` times a pair: the per-pair Spearman
rank correlation with the true score (``models.simulator.true_score``) of each outcome
measure (``models.episode_outcomes.compute``), of the default objective's score
(``models.objective``) and of the truth's own components (``T_*``: tracking error,
logged effort, true unintended motion), averaged over patient-tasks per group. A study on
the training population (101), not a timing: it says where the objective's misses come
from, and what a new measure would have to follow (docs/benchmarks.md, issue 25).

    nice -n 10 .venv/bin/python -m bench.truth_components --population 101 --patients 16
"""

from __future__ import annotations

import argparse

import numpy as np

from models.episode_outcomes import compute
from models.objective import Objective
from models.simulator import paper_grid, sample_population, simulate_episodes, true_score
from models.stats import spearman

TRUTH_PARTS = ("tracking_mae_deg", "effort_sum_mean", "unintended_motion_deg_per_min")


def _pair_means(eps: list, objective: Objective) -> tuple[list, dict[str, np.ndarray]]:
    by: dict[tuple[float, float], dict[str, list[float]]] = {}
    for e, o in zip(eps, compute(eps), strict=True):
        d = by.setdefault(e.pair, {})
        d.setdefault("truth", []).append(true_score(e))
        d.setdefault("score", []).append(objective.score(o.metrics))
        for k, v in o.metrics.items():
            d.setdefault(k, []).append(np.nan if v is None else float(v))
        for k in TRUTH_PARTS:
            d.setdefault(f"T_{k}", []).append(float(e.truth[k]))
    pairs = sorted(by)
    cols = {
        k: np.array(
            [np.nanmean(by[p][k]) if np.isfinite(by[p][k]).any() else np.nan for p in pairs]
        )
        for k in by[pairs[0]]
    }
    return pairs, cols


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=101, help="population seed (training: 101)")
    ap.add_argument("--patients", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=4, help="episodes a pair")
    ap.add_argument("--noise-seed", type=int, default=0)
    args = ap.parse_args()
    pop = sample_population(args.patients, args.population)
    drift = [p for p in pop if p.sensor_drift > 0]
    groups = {
        "drifting sensor": drift,
        "others": [p for p in pop if p.sensor_drift == 0][: len(drift)],
    }
    objective = Objective.make()
    found: dict[tuple[str, str], list[float]] = {}
    for group, profiles in groups.items():
        for prof in profiles:
            for task in ("vertical", "horizontal"):
                eps = simulate_episodes(
                    task, paper_grid(), profile=prof, episodes_per_pair=args.episodes,
                    seed=args.noise_seed,
                )  # fmt: skip
                _, cols = _pair_means(eps, objective)
                truth = cols["truth"]
                for k, v in cols.items():
                    ok = np.isfinite(v)
                    if k == "truth" or ok.sum() < 10 or np.nanstd(v) == 0:
                        continue
                    r = spearman(v[ok], truth[ok])
                    if r is not None:
                        found.setdefault((group, k), []).append(r)
    print(
        f"population {args.population}: "
        + ", ".join(f"{g} {len(p)} patients" for g, p in groups.items())
    )
    names = sorted(
        {k for _, k in found}, key=lambda k: -abs(np.mean(found.get(("others", k), [0])))
    )
    print(f"{'per-pair Spearman with the true score':42s} " + " ".join(f"{g:>16s}" for g in groups))
    for k in names:
        row = [np.mean(found[(g, k)]) if (g, k) in found else np.nan for g in groups]
        print(f"{k:42s} " + " ".join(f"{v:+16.2f}" for v in row))


if __name__ == "__main__":
    main()
