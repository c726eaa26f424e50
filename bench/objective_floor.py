"""How low the regret can go with these recordings: the objective against the truth itself.

For each simulated patient and task, the paper grid is recorded with ``--episodes``
episodes a pair, with the recording seeds ``exotune validate --design grid`` uses
(``backend.validate.recording_seed``). The same episodes are then ranked four ways, each
through the product's own assessment (``backend.recommendations.assessment.assess_task``
on the default bounds: what ``GET /recommendations`` answers):

* **objective**: the shipped default objective's score of every episode (its outcome
  measures, ``models.episode_outcomes.compute``): what the product ranks by;
* **truth** (the oracle): the simulator's own true score of every episode
  (``models.simulator.true_score``: that episode's tracking error, logged effort and true
  unintended motion), which no log shows. No objective computed from a log ranks the
  recorded episodes better than their own truth does;
* **truth without tracking**, **truth without unintended**: the true score with one of
  its parts left out (``true_score(..., without=...)``): what an objective that measured
  the rest exactly and that part not at all would reach, so what a perfect measure of
  each part is worth.

All four are scored by the normalised regret of ``models.ground_truth`` (the pair's true
value over ``TRUTH_EPISODES`` other episodes; 0 = the grid's best pair, 1 = its median).
What the oracle leaves is the floor the recording sets: ``--episodes`` at a pair do not
tell pairs apart whose true values are close. The objective's regret above it is what a
better objective could remove (issue 25).

    nice -n 10 .venv/bin/python -m bench.objective_floor --seed 202 --noise-seeds 0 1 2 3 4
    nice -n 10 .venv/bin/python -m bench.objective_floor --seed 101 --episodes 16
    nice -n 10 .venv/bin/python -m bench.objective_floor --seed 303 --rankings objective truth

The episodes are scored in memory, not written as CSV files and imported as the harness
does; the objective's and the truth's figures equal ``exotune validate --design grid``
and ``exotune validate --design grid --oracle`` on the same seeds (which also runs the
adaptive design ranked by the truth). This script ranks one recording four ways, so the
four are paired.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backend.recommendations.assessment import assess_task  # noqa: E402
from backend.recommendations.evidence import Evidence  # noqa: E402
from backend.recommendations.objective import DEFAULT_BOUNDS  # noqa: E402
from backend.validate import TASKS, recording_seed  # noqa: E402
from models.episode_outcomes import compute  # noqa: E402
from models.ground_truth import TrueValues, regret  # noqa: E402
from models.objective import Objective  # noqa: E402
from models.simulator import (  # noqa: E402
    PatientProfile,
    paper_grid,
    sample_population,
    simulate_episodes,
    true_score,
)

#: The rankings, and the parts of the true score each leaves out (None: the objective).
RANKINGS: dict[str, tuple[str, ...] | None] = {
    "objective": None,
    "truth": (),
    "truth_without_tracking": ("tracking",),
    "truth_without_unintended": ("unintended",),
}


def recommend(task: str, pairs: np.ndarray, scores: np.ndarray) -> tuple[float, float]:
    """The pair ``assess_task`` recommends from these episodes' scores: the evidence
    ``load_evidence`` reads of a patient with these episodes and nothing else stored."""
    ev = Evidence(
        patient_id=0, patient_code="SIM", task=task, outcomes=(), objective=Objective.make(),
        objective_stored=False, objective_updated_at=None,
        bounds={k: list(v) for k, v in DEFAULT_BOUNDS.items()}, bounds_source="default",
        pairs=pairs, scores=scores,
    )  # fmt: skip
    b, t = assess_task(ev).require().recommended
    return float(b), float(t)


def run_case(
    profile: PatientProfile,
    task: str,
    index: int,
    seed: int,
    episodes: int,
    noise_seed: int,
    rankings: tuple[str, ...] = tuple(RANKINGS),
) -> dict[str, Any]:
    grid = paper_grid()
    eps = simulate_episodes(
        task, grid, profile=profile, episodes_per_pair=episodes, duration_s=40.0,
        seed=recording_seed(seed, noise_seed, index),
    )  # fmt: skip
    pairs = np.array([e.pair for e in eps], dtype=float)
    objective = Objective.make()
    truth = TrueValues(profile, task, duration_s=40.0)
    out: dict[str, Any] = {
        "profile": profile.name,
        "task": task,
        "noise_seed": noise_seed,
        "drifting_sensor": profile.sensor_drift > 0,
    }
    for name in rankings:
        left_out = RANKINGS[name]
        if left_out is None:
            scores = np.array([objective.score(o.metrics) for o in compute(eps)])
        else:
            scores = np.array([true_score(e, without=left_out) for e in eps])
        chosen = recommend(task, pairs, scores)
        out[name] = {"pair": list(chosen), "regret": regret(truth, grid, chosen)}
    return out


def summary(cases: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in [n for n in RANKINGS if cases and n in cases[0]]:
        r = np.array([c[name]["regret"] for c in cases])
        drift = np.array([c["drifting_sensor"] for c in cases])
        out[name] = {
            "mean": float(r.mean()),
            "worst": float(r.max()),
            "above_0.5": int((r > 0.5).sum()),
            "cases": len(r),
            "drifting_sensor_mean": float(r[drift].mean()) if drift.any() else None,
            "others_mean": float(r[~drift].mean()) if (~drift).any() else None,
        }
    if not cases or not {"objective", "truth"} <= set(cases[0]):
        return out
    diff = np.array([c["objective"]["regret"] - c["truth"]["regret"] for c in cases])
    half = 1.96 * diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    out["objective_minus_truth"] = {
        "mean": float(diff.mean()),
        "ci95": [float(diff.mean() - half), float(diff.mean() + half)],
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=202, help="population seed (default 202)")
    ap.add_argument("--profiles", type=int, default=8)
    ap.add_argument("--episodes", type=int, default=4, help="episodes a pair")
    ap.add_argument("--noise-seeds", type=int, nargs="+", default=[0])
    ap.add_argument(
        "--rankings",
        nargs="+",
        choices=list(RANKINGS),
        default=list(RANKINGS),
        help="the rankings to compute (default: all four)",
    )
    ap.add_argument("--json", type=Path, help="write every case and the summary here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cases = []
    for noise_seed in args.noise_seeds:
        for i, prof in enumerate(sample_population(args.profiles, args.seed)):
            for task in TASKS:
                c = run_case(
                    prof, task, i, args.seed, args.episodes, noise_seed, tuple(args.rankings)
                )
                cases.append(c)
                print(
                    f"noise {noise_seed} {c['profile']:10s} {task:10s} "
                    + ("drifting " if c["drifting_sensor"] else "         ")
                    + " ".join(f"{n} {c[n]['regret']:6.3f}" for n in args.rankings),
                    flush=True,
                )
    s = summary(cases)
    print(
        f"population {args.seed}, {args.profiles} profiles x {len(TASKS)} tasks, noise seeds "
        f"{args.noise_seeds}, {args.episodes} episodes a pair ({time.perf_counter() - t0:.0f} s)"
    )
    for name in args.rankings:
        v = s[name]
        print(
            f"  {name:26s} mean regret {v['mean']:.3f}, worst {v['worst']:.3f}, "
            f"{v['above_0.5']} of {v['cases']} above 0.5"
        )
    d = s.get("objective_minus_truth")
    if d:
        print(
            f"  objective minus truth, paired: {d['mean']:+.3f} "
            f"({d['ci95'][0]:+.3f} to {d['ci95'][1]:+.3f})"
        )
    if args.json:
        args.json.write_text(
            json.dumps(
                {"args": {**vars(args), "json": str(args.json)}, "summary": s, "cases": cases},
                indent=1,
            )  # fmt: skip
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
