"""What the card's confidence says: about the score, and about the truth (issue 25).

    .venv/bin/python -m bench.confidence_check [--profiles 48] [--episodes 4]
        [--reference-episodes 12] [--json FILE]

Training population only (``models.ground_truth.TRAINING_SEED``). Per patient-task it
records the paper's grid ``--episodes`` times a pair (``bench/choose_objective.py``'s
recording), scores every episode by the shipped ``balanced`` objective, fits the pair
surface and assesses it as the card does (``models.surrogate.assess`` over the recorded
lattice out to the default bounds 10..65, ``MIN_DELTA``), and checks the recommended pair
two ways:

* **by the truth**: truly within delta, regret <= 0.05 (what ``exotune validate``
  reports as calibration);
* **by the score itself**: within the assessment's own delta of the best grid pair's
  expected score, that expectation taken over ``--reference-episodes`` fresh episodes a
  pair (other noise) scored by the same objective.

Both are reported per band of stated confidence (``backend.validate.CONFIDENCE_BANDS``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.recommendations.objective import DEFAULT_BOUNDS as PRODUCT_BOUNDS  # noqa: E402
from backend.validate import confidence_bands  # noqa: E402
from bench.choose_objective import record_population, without_sensors  # noqa: E402
from models import objective as obj  # noqa: E402
from models.episode_outcomes import compute  # noqa: E402
from models.ground_truth import TRAINING_SEED, regret  # noqa: E402
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402
from models.surrogate import Bounds, assess, fit_surrogate, recorded_lattice  # noqa: E402

DEFAULT_BOUNDS = Bounds.parse(PRODUCT_BOUNDS)  # the bounds a task has until a clinician sets some
REFERENCE_SEED = 777  # the fresh episodes' noise: not the recording's


def expected_scores(objective: obj.Objective, profile, task: str, episodes: int) -> dict:
    """Per grid pair, the objective's mean score over ``episodes`` fresh episodes."""
    eps = simulate_episodes(
        task, paper_grid(), profile=profile, episodes_per_pair=episodes,
        seed=REFERENCE_SEED, paired=True,
    )  # fmt: skip
    outs = compute(eps)
    per: dict[tuple[float, float], list[float]] = {}
    for e, s in zip(eps, objective.scores([o.metrics for o in outs]), strict=True):
        per.setdefault(e.pair, []).append(float(s))
    return {p: float(np.mean(v)) for p, v in per.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", type=int, default=48)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--reference-episodes", type=int, default=12)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    objective = obj.Objective.make("balanced")
    profiles = {p.name: p for p in sample_population(args.profiles, TRAINING_SEED)}
    cases = without_sensors(record_population(TRAINING_SEED, args.profiles, args.episodes, 40.0))
    confs, by_truth, by_score = [], [], []
    for c in cases:
        pairs = np.asarray(c["pairs"], float)
        scores = np.asarray(objective.scores(c["metrics"]), float)
        surrogate = fit_surrogate(pairs, scores, DEFAULT_BOUNDS)
        a = assess(surrogate, recorded_lattice(surrogate, to_bounds=True), min_delta=obj.MIN_DELTA)
        rec = (float(a.recommended[0]), float(a.recommended[1]))
        expected = expected_scores(
            objective, profiles[c["profile"]], c["task"], args.reference_episodes
        )
        confs.append(a.confidence)
        by_truth.append(regret(c["truth"], c["grid"], rec) <= 0.05 + 1e-12)
        by_score.append(expected.get(rec, -np.inf) >= max(expected.values()) - a.delta)
    result = {
        "profiles": args.profiles,
        "episodes": args.episodes,
        "reference_episodes": args.reference_episodes,
        "cases": len(confs),
        "mean_confidence": float(np.mean(confs)),
        "by_truth": {
            "share": float(np.mean(by_truth)),
            "bands": confidence_bands(confs, by_truth),
        },
        "by_score": {
            "share": float(np.mean(by_score)),
            "bands": confidence_bands(confs, by_score),
        },
        "seconds": time.perf_counter() - t0,
    }
    print(f"{len(confs)} patient-tasks, mean stated confidence {result['mean_confidence']:.2f}")
    for key, label in (
        ("by_truth", "truly within delta"),
        ("by_score", "within delta by the score"),
    ):
        print(f"{label}: {result[key]['share']:.2f}")
        for b in result[key]["bands"]:
            if b["cases"]:
                s = b["share_within_delta"]
                print(
                    f"  stated {b['low']:.1f}-{b['high']:.1f}: {b['cases']:3d} cases, mean stated "
                    f"{b['mean_confidence']:.2f}, within {s['mean']:.2f} [{s['ci_low']:.2f}, {s['ci_high']:.2f}]"
                )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
