"""The guard and its off-policy intervals on simulated patients (``models.guard_check``).

For each patient (a population's or named profiles) and task, over noise seeds:
record the paper grid (10 episodes a pair, the demo's 490), let the guard decide
against holding the recorded pair of highest mean clinical score, and compare with
the truth: regret of held / guarded / unguarded, the oracle's headroom, the guard's
decisions, interval coverage and rank correlation.  Choose settings on the
training population (``--population 101``), report the held-out ones (202, 303).

    nice -n 10 .venv/bin/python -m bench.bench_guard --population 202 --patients 6
    nice -n 10 .venv/bin/python -m bench.bench_guard --profiles typical,fatigue-prone,...
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from models.guard import AGREE
from models.guard_check import CaseCheck, check_case, summarise
from models.simulator import PatientProfile, sample_population


def _row(c: CaseCheck) -> str:
    d = c.decision
    gain = d["gain"]
    g = (
        "-"
        if gain is None
        else f"{gain['mean']:+.3f} [{gain['ci_low']:+.3f}, {gain['ci_high']:+.3f}]"
    )
    og = d.get("objective_gain")
    if og is not None:
        g += f" objective {og['mean']:+.2f} [{og['ci_low']:+.2f}, {og['ci_high']:+.2f}]"
    unguarded = "-" if c.regret_unguarded is None else f"{c.regret_unguarded:.3f}"
    return (
        f"{c.profile:18s} {c.task:10s} seed {c.noise_seed}: held {c.regret_held:.3f} guarded "
        f"{c.regret_guarded:.3f} unguarded {unguarded} headroom {c.headroom:.3f} offered "
        f"{'yes' if d['offered'] else 'no '} ({'right' if c.right else 'WRONG'}) gain {g} "
        f"coverage {c.covered}/{c.valued} rank {c.rank_clinical:.2f}/{c.rank_score:.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=None, help="population seed")
    ap.add_argument("--patients", type=int, default=6)
    ap.add_argument("--profiles", default=None, help="named profiles, comma-separated")
    ap.add_argument("--noise-seeds", default="1,2")
    ap.add_argument("--tasks", default="vertical,horizontal")
    ap.add_argument("--select", default="lcb", choices=("lcb", "mean"))
    ap.add_argument("--no-split", action="store_true", help="choose and value on every episode")
    ap.add_argument(
        "--agree",
        default=AGREE,
        choices=("lcb", "mean", "none"),
        help="how the objective must agree before a change is offered (none: reward alone)",
    )
    ap.add_argument("--json", default=None, help="write every case and the summary here")
    args = ap.parse_args()
    profiles: list[PatientProfile | str] = []
    if args.population is not None:
        profiles += sample_population(args.patients, args.population)
    if args.profiles:
        profiles += args.profiles.split(",")
    if not profiles:
        ap.error("give --population and/or --profiles")
    cases = []
    t0 = time.perf_counter()
    for prof in profiles:
        for task in args.tasks.split(","):
            for seed in (int(s) for s in args.noise_seeds.split(",")):
                c = check_case(
                    prof,
                    task,
                    noise_seed=seed,
                    select=args.select,
                    split=not args.no_split,
                    agree=None if args.agree == "none" else args.agree,
                )
                cases.append(c)
                print(_row(c), flush=True)
    summary = summarise(cases)
    by_profile: dict[str, Any] = {}
    for c in cases:
        by_profile.setdefault(c.profile, []).append(c.headroom)
    summary["headroom_by_profile"] = {k: float(np.mean(v)) for k, v in by_profile.items()}
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(summary, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cases": [c.as_dict() for c in cases], "summary": summary}, f, default=str)


if __name__ == "__main__":
    main()
