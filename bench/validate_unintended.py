"""Validate the measures of motion the person did not drive (issue 25).

    .venv/bin/python bench/validate_unintended.py --seed 101 [--profiles 16] [--episodes 2]
        [--duration 40] [--json]

Draws ``--profiles`` simulated users (``models.simulator.sample_population``, which
includes users whose effort sensor picks up slow correlated noise), simulates each on
both tasks over the paper's 7 x 7 grid with ``--episodes`` common-random-number
episodes per pair and the lab annotations (``annotate=True``: ``fighting``,
``intention``, ``daq_0``/``daq_1`` with sensor-like noise), computes the outcome
metrics with the annotation and pressure channels, and reports per metric:

* ``pair~truth``: per (profile, task), Spearman's rho across the 49 pairs between the
  metric's per-pair mean and the simulator's true unintended motion (deg/min), mean
  over the patient-tasks whose truth varies (a metric constant there counts 0: it
  cannot rank them);
* ``pair~fighting``: the same against the per-pair mean of the annotated fighting share;
* ``episode~fighting``: per-episode Spearman with the annotated fighting share, over
  every episode of the population pooled (what ``exotune outcomes-check`` reports for
  a folder of logs);
* the same three over the users with a drifting sensor only.

Choose definitions and constants on the training population (101); report 202 and 303.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from models.outcomes import outcomes_many  # noqa: E402
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402
from models.stats import spearman  # noqa: E402

TASKS = ("vertical", "horizontal")
METRICS = (
    "low_drive_motion",
    "unintended_motion",
    "fighting_share",
    "interaction_force",
    "effort_without_motion",
    "cocontraction",
    "effort_mean",
)


def record(seed: int, profiles: int, episodes: int, duration_s: float) -> list[dict]:
    """Per episode: profile, task, pair, drifting sensor, truth, annotated share, metrics."""
    rows = []
    for prof in sample_population(profiles, seed):
        for task in TASKS:
            eps = simulate_episodes(
                task, paper_grid(), profile=prof, episodes_per_pair=episodes,
                duration_s=duration_s, seed=seed + 10_000, paired=True, annotate=True,
            )  # fmt: skip
            lengths = [len(e.time_s) for e in eps]
            starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])

            def cat(get, eps=eps):
                return np.concatenate([get(e) for e in eps])

            fighting = np.nan_to_num(cat(lambda e: e.channels["fighting"])) > 0.5
            pressure = np.stack([cat(lambda e, c=c: e.channels[c]) for c in ("daq_0", "daq_1")])
            outs = outcomes_many(
                cat(lambda e: e.time_s), cat(lambda e: e.angle_deg),
                cat(lambda e: e.biceps_effort), cat(lambda e: e.triceps_effort),
                starts, fighting, pressure,
            )  # fmt: skip
            for e, o in zip(eps, outs, strict=True):
                rows.append(
                    {
                        "cell": (prof.name, task),
                        "pair": e.pair,
                        "drift": prof.sensor_drift > 0,
                        "truth": e.truth["unintended_motion_deg_per_min"],
                        "fighting": o.metrics["fighting_share"],
                        **{m: o.metrics[m] for m in METRICS},
                    }
                )
    return rows


def _pair_rho(rows: list[dict], metric: str, against: str) -> list[float]:
    out = []
    for cell in sorted({r["cell"] for r in rows}):
        rr = [r for r in rows if r["cell"] == cell]
        pairs = sorted({r["pair"] for r in rr})

        def mean(key: str, rr: list[dict] = rr, pairs: list = pairs) -> np.ndarray:
            return np.array([np.mean([r[key] or 0.0 for r in rr if r["pair"] == p]) for p in pairs])

        truth = mean(against)
        if np.ptp(truth) == 0:
            continue
        rho = spearman(mean(metric), truth)
        out.append(0.0 if rho is None else rho)
    return out


def summary(rows: list[dict]) -> dict[str, dict[str, float | int | None]]:
    res = {}
    for m in METRICS:
        entry: dict[str, float | int | None] = {}
        for tag, sel in (("", rows), ("drift_", [r for r in rows if r["drift"]])):
            if not sel:
                continue
            pt, pf = _pair_rho(sel, m, "truth"), _pair_rho(sel, m, "fighting")
            ep = spearman(
                np.array([r[m] or 0.0 for r in sel]), np.array([r["fighting"] for r in sel])
            )
            entry[f"{tag}pair~truth"] = float(np.mean(pt)) if pt else None
            entry[f"{tag}pair~fighting"] = float(np.mean(pf)) if pf else None
            entry[f"{tag}episode~fighting"] = ep
            entry[f"{tag}cells"] = len(pt)
            entry[f"{tag}episodes"] = len(sel)
        res[m] = entry
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--profiles", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = summary(record(args.seed, args.profiles, args.episodes, args.duration))
    if args.json:
        print(json.dumps(res, indent=1))
        return 0

    def f(v: float | int | None) -> str:
        return "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))

    print(f"seed {args.seed}, {args.profiles} profiles, {args.episodes} episodes a pair")
    print("metric | pair~truth | pair~fighting | episode~fighting | drifting sensor: same three")
    for m, e in res.items():
        print(
            f"{m} | {f(e.get('pair~truth'))} | {f(e.get('pair~fighting'))} | "
            f"{f(e.get('episode~fighting'))} | {f(e.get('drift_pair~truth'))} / "
            f"{f(e.get('drift_pair~fighting'))} / {f(e.get('drift_episode~fighting'))} "
            f"({e.get('cells')} cells, {e.get('episodes')} episodes)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
