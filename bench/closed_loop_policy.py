"""A small measurement, not the harness: the MQF dynamic policy in closed loop against static pairs.

For each profile of the held-out population and each task: record the paper grid
(2 episodes per pair, 40 s), train MQF (``max_steps=1000, replicates=1``, one
torch thread, the config's default reward), then run the policy in closed loop
on the simulator, held by the device limits (``models.policy`` defaults) and
free (``min_dwell_s=0, max_step=None``), and score both like the static pairs
(``models.ground_truth.TrueValues``: 20 common-random-number episodes).  Regret is
``(best grid pair - value) / (best - median)`` (``models.ground_truth.value_regret``, the
scale ``models.ground_truth.regret`` puts a static pair on; ``exotune validate --mqf`` uses
the same functions).

    .venv/bin/python -m bench.closed_loop_policy [profiles] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from models.config import MQFConfig
from models.episode import Episode
from models.ground_truth import HELDOUT_SEED, TrueValues, value_regret
from models.simulator import paper_grid, sample_population, simulate_episodes
from models.train import fit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("profiles", nargs="?", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for prof in sample_population(args.profiles, HELDOUT_SEED):
        for task in ("vertical", "horizontal"):
            t0 = time.perf_counter()
            eps: list[Episode] = list(
                simulate_episodes(task, paper_grid(), profile=prof, episodes_per_pair=2, seed=11)
            )
            cfg = MQFConfig.from_overrides({"max_steps": 1000, "replicates": 1, "torch_threads": 1})
            model = fit(eps, cfg, task=task)
            t1 = time.perf_counter()
            truth = TrueValues(prof, task)
            grid = truth.of(paper_grid())
            best = max(grid, key=lambda p: grid[p])
            rng = model.manifest["trained_range"]
            held = truth.closed_loop(model.policy, trained_range=rng)
            free = truth.closed_loop(
                model.policy, min_dwell_s=0.0, max_step=None, trained_range=rng
            )
            t2 = time.perf_counter()
            assert held["mean"] is not None and free["mean"] is not None
            row = {
                "profile": prof.name,
                "task": task,
                "best_pair": best,
                "best": grid[best],
                "held": held,
                "free": free,
                "regret_held": value_regret(truth, paper_grid(), held["mean"]),
                "regret_free": value_regret(truth, paper_grid(), free["mean"]),
                "train_s": round(t1 - t0, 1),
                "closed_loop_s": round(t2 - t1, 1),
            }
            rows.append(row)
            if not args.json:
                print(
                    f"{prof.name} {task:10s} best {best} regret held {row['regret_held']:.3f} "
                    f"free {row['regret_free']:.3f} ({row['closed_loop_s']} s closed loop)",
                    flush=True,
                )
    summary = {
        k: {
            "mean": float(np.mean([r[k] for r in rows])),
            "worst": float(np.max([r[k] for r in rows])),
        }
        for k in ("regret_held", "regret_free")
    }
    if args.json:
        print(json.dumps({"rows": rows, "summary": summary}, indent=2))
    else:
        for k, v in summary.items():
            print(f"{k}: mean {v['mean']:.3f}, worst {v['worst']:.3f}")


if __name__ == "__main__":
    main()
