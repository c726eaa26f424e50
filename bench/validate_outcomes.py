"""Validate the outcome metrics against the simulator's ground truth.

    .venv/bin/python bench/validate_outcomes.py [--profiles 16] [--seed 1] [--episodes 2]
        [--duration 40] [--json]

Draws ``--profiles`` simulated users (``models.simulator.sample_population``),
simulates each on both tasks over the paper's 7 x 7 grid (``paper_grid()``) with
``--episodes`` common-random-number episodes per pair (``paired=True``: every pair
sees the same user realisation, so pairs differ only by their thresholds), computes
the outcome metrics of every episode (``models.outcomes.outcomes_many``) and, per
profile and task, the Spearman rank correlation across the 49 pairs between each
metric's per-pair mean and the per-pair mean of the ground truth it stands for.

Correlations are *oriented*: the metric is negated when higher is better, every
truth is "more is worse", so +1 means the metric ranks the pairs exactly as the
truth does, whatever the metric's direction.  A (profile, task) whose truth is
constant across the pairs (e.g. no unintended motion at any pair) cannot rank and
is left out of that metric's figures (the count used is printed).

Writes bench/out/validate_outcomes.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from models.outcomes import METRICS, outcomes_many  # noqa: E402
from models.stats import spearman  # noqa: E402

DIRECTION = {m.name: m.direction for m in METRICS}
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402

TASKS = ("vertical", "horizontal")

#: The truth each metric stands for (simulator truth keys; all "more is worse").
TRUTH_OF = {
    "rom_deg": "tracking_rmse_deg",
    "range_deg": "tracking_rmse_deg",
    "movements_per_min": "tracking_rmse_deg",
    "excursion_per_min": "tracking_rmse_deg",
    "sparc": "tracking_rmse_deg",
    "speed_peaks": "tracking_rmse_deg",
    "onset_latency_s": "onset_delay_s",
    "effort_to_move": "voluntary_effort_moving_mean",
    "effort_without_motion": "voluntary_effort_still_mean",
    "cocontraction": "voluntary_effort_moving_mean",
    "unintended_motion": "unintended_motion_deg_per_min",
    "low_drive_motion": "unintended_motion_deg_per_min",
}
#: Further (metric, truth) rows, for information: the overall voluntary effort the
#: issue names, and the absolute tracking error the ground-truth score uses.
EXTRA_ROWS = (
    ("effort_to_move", "voluntary_effort_mean"),
    ("effort_without_motion", "voluntary_effort_mean"),
    ("cocontraction", "voluntary_effort_mean"),
    ("rom_deg", "tracking_mae_deg"),
    ("movements_per_min", "tracking_mae_deg"),
    ("onset_latency_s", "tracking_rmse_deg"),
)
ROWS = tuple(TRUTH_OF.items()) + EXTRA_ROWS


def _pair_means(values: list[float | None], keys: list[tuple], pairs: list[tuple]) -> np.ndarray:
    acc: dict[tuple, list[float]] = {p: [] for p in pairs}
    for v, k in zip(values, keys, strict=True):
        if v is not None:
            acc[k].append(v)
    return np.array([np.mean(acc[p]) if acc[p] else np.nan for p in pairs])


def profile_correlations(
    profile, *, episodes: int, duration_s: float, seed: int, pairs: list[tuple] | None = None
) -> dict[str, dict[str, float | None]]:
    """Per task: ``{"metric|truth": oriented Spearman rho}`` for one simulated profile."""
    pairs = pairs or paper_grid()
    eps = simulate_episodes(
        list(TASKS),
        pairs,
        profile=profile,
        episodes_per_pair=episodes,
        duration_s=duration_s,
        seed=seed,
        paired=True,
    )
    lengths = [e.samples for e in eps]
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    outs = outcomes_many(
        np.concatenate([e.time_s for e in eps]),
        np.concatenate([e.angle_deg for e in eps]),
        np.concatenate([e.biceps_effort for e in eps]),
        np.concatenate([e.triceps_effort for e in eps]),
        starts,
    )
    result: dict[str, dict[str, float | None]] = {}
    for task in TASKS:
        idx = [i for i, e in enumerate(eps) if e.task == task]
        keys = [(eps[i].biceps_threshold, eps[i].triceps_threshold) for i in idx]
        per: dict[str, float | None] = {}
        for name, truth_key in ROWS:
            metric = _pair_means([outs[i].metrics[name] for i in idx], keys, pairs)
            truth = _pair_means([eps[i].truth[truth_key] for i in idx], keys, pairs)
            oriented = -metric if DIRECTION[name] == "higher" else metric
            per[f"{name}|{truth_key}"] = spearman(oriented, truth)
        result[task] = per
    return result


def validate(
    profiles: int = 16,
    seed: int = 1,
    episodes: int = 2,
    duration_s: float = 40.0,
    pairs: list[tuple] | None = None,
) -> dict:
    """Correlation table: per metric mean, worst (profile, task) and cells used."""
    pop = sample_population(profiles, seed)
    cells: dict[str, list[tuple[str, str, float]]] = {f"{m}|{t}": [] for m, t in ROWS}
    for p in pop:
        res = profile_correlations(
            p, episodes=episodes, duration_s=duration_s, seed=seed, pairs=pairs
        )
        for task, per in res.items():
            for name, rho in per.items():
                if rho is not None:
                    cells[name].append((p.name, task, rho))
    table: dict[str, dict[str, Any]] = {}
    for key, vals in cells.items():
        name, truth_key = key.split("|")
        if not vals:
            table[key] = {
                "metric": name,
                "truth": truth_key,
                "mean": None,
                "worst": None,
                "cells": 0,
            }
            continue
        rhos = np.array([v[2] for v in vals])
        w = int(np.argmin(rhos))
        table[key] = {
            "metric": name,
            "truth": truth_key,
            "mean": float(rhos.mean()),
            "worst": float(rhos[w]),
            "worst_profile": f"{vals[w][0]} {vals[w][1]}",
            "cells": len(vals),
        }
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profiles", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    table = validate(args.profiles, args.seed, args.episodes, args.duration)
    elapsed = time.perf_counter() - t0
    out = ROOT / "bench" / "out"
    out.mkdir(parents=True, exist_ok=True)
    payload = {"args": vars(args), "seconds": elapsed, "table": table}
    (out / "validate_outcomes.json").write_text(json.dumps(payload, indent=2))
    if args.json:
        print(json.dumps(payload, indent=2))
        return
    cells = 2 * args.profiles
    print(
        f"{args.profiles} profiles (seed {args.seed}) x {len(TASKS)} tasks x 49 pairs x "
        f"{args.episodes} episodes of {args.duration:g} s; {elapsed:.0f} s"
    )
    print("| metric | truth | mean rho | worst rho (profile, task) | cells |")
    print("| --- | --- | ---: | --- | ---: |")
    for r in table.values():
        name = r["metric"]
        if r["mean"] is None:
            print(f"| `{name}` | `{r['truth']}` | - | - | 0/{cells} |")
            continue
        print(
            f"| `{name}` | `{r['truth']}` | {r['mean']:.2f} | {r['worst']:.2f} "
            f"({r['worst_profile']}) | {r['cells']}/{cells} |"
        )


if __name__ == "__main__":
    main()
