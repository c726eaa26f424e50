"""Choose ``models.comparisons.PREFERENCE_SD`` on the training population (ADR 0026).

Runs ``exotune validate --design adaptive --preferences N`` (``backend.validate.run``) on
the training population (seed 101) for each candidate probit scale, and once without
preferences, and prints each one's mean regret of the adaptive design. Never run on the
held-out populations (202, 303): those report the chosen setting only.

    nice -n 10 .venv/bin/python bench/choose_preference_sd.py --sd 0.25 0.5 1 --profiles 4 \\
        --noise-seeds 0 1 --preferences 5
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from backend import validate
from models import comparisons
from models.ground_truth import TRAINING_SEED


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sd", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    ap.add_argument("--baseline", action="store_true", help="also run without preferences")
    ap.add_argument("--profiles", type=int, default=4)
    ap.add_argument("--noise-seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--preferences", type=int, default=5)
    ap.add_argument("--budget", type=int, default=20)
    args = ap.parse_args()
    settings: list[tuple[str, float | None, int]] = [
        (f"sd {sd:g}", sd, args.preferences) for sd in args.sd
    ]
    if args.baseline:
        settings.append(("no preferences", None, 0))
    for name, sd, prefs in settings:
        regrets = []
        for noise in args.noise_seeds:
            if sd is not None:
                comparisons.PREFERENCE_SD = sd
            r = validate.run(
                profiles=args.profiles,
                design="adaptive",
                seed=TRAINING_SEED,
                budget=args.budget,
                preferences=prefs,
                noise_seed=noise,
            )
            m = r["summary"]["methods"]["adaptive (proposals)"]
            regrets.append(m["mean"])
            print(
                json.dumps(
                    {
                        "setting": name,
                        "noise_seed": noise,
                        "mean": m["mean"],
                        "worst": m["worst"],
                        "seconds": round(r["seconds"]),
                    }
                ),
                flush=True,
            )
        print(
            json.dumps({"setting": name, "mean over noise seeds": float(np.mean(regrets))}),
            flush=True,
        )


if __name__ == "__main__":
    main()
