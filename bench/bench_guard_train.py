"""Training a task's model and valuing it (the guard) on one core, and the check against the data.

For the demo patient's 490 episodes a task (``backend.demo``: profile ``typical``, the paper grid,
10 episodes a pair, 40 s, seed 7) and, with ``--population``, a few simulated patients of
the training population recorded the same way: train each task's model with the shipped
settings on one torch thread (run it under ``taskset -c 0``), time the training and the
guard's decision (``models.guard.decide``, part of ``finish()``), and print the rank
correlation the health check reads (``evaluation.data_rank_correlation``,
``models.train.check_against_data``; the check is switched off here so that every run
is measured).

    nice -n 10 taskset -c 0 .venv/bin/python -m bench.bench_guard_train [--population 2]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import models.train as train
from models.config import MQFConfig
from models.guard import decide
from models.objective import Objective
from models.ope import objective_table, phase_table
from models.rewards import RewardSpec
from models.simulator import paper_grid, sample_population, simulate_episodes

DEMO_TASKS = ("vertical", "horizontal")


def measure(name: str, episodes: list, task: str) -> dict:
    cfg = MQFConfig.from_overrides({"torch_threads": 1})
    t0 = time.perf_counter()
    run = train.iter_fit(episodes, cfg, task=task)
    for _ in run:
        pass
    t1 = time.perf_counter()
    model = run.finish()
    t2 = time.perf_counter()
    task_eps = [e for e in episodes if e.task == task]
    table = phase_table(task_eps, RewardSpec.make("clinical"))
    scored = objective_table(task_eps, Objective.make())
    rec = model.manifest["recommendations"][task]
    decide(table, (rec["biceps_threshold"], rec["triceps_threshold"]), objective=scored)
    t3 = time.perf_counter()
    dyn = rec["dynamic"]
    return {
        "patient": name,
        "task": task,
        "episodes": len(task_eps),
        "steps": model.manifest["training"]["steps"],
        "stop_reason": model.manifest["training"]["stop_reason"],
        "train_s": round(t1 - t0, 1),
        "finish_s": round(t2 - t1, 1),
        "guard_s": round(t3 - t2, 2),
        "total_s": round(t2 - t0, 1),
        "data_rank_correlation": model.manifest["evaluation"]["data_rank_correlation"][task],
        "offered": dyn["offered"],
        "gain": dyn["gain"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=0, help="patients of population 101")
    ap.add_argument("--no-demo", action="store_true")
    args = ap.parse_args()
    train.DATA_MIN_RANK = -1.0  # measure every run (the check itself is tested)
    print(f"cpu affinity {sorted(os.sched_getaffinity(0))}, load {os.getloadavg()}", flush=True)
    rows = []
    if not args.no_demo:
        eps = simulate_episodes(
            list(DEMO_TASKS), paper_grid(), profile="typical", episodes_per_pair=10, seed=7
        )
        for task in DEMO_TASKS:
            rows.append(measure("demo", list(eps), task))
            print(json.dumps(rows[-1]), flush=True)
    for prof in sample_population(args.population, 101):
        eps = simulate_episodes(
            "vertical", paper_grid(), profile=prof, episodes_per_pair=10, seed=1
        )
        rows.append(measure(prof.name, list(eps), "vertical"))
        print(json.dumps(rows[-1]), flush=True)
    print(f"load after {os.getloadavg()}")


if __name__ == "__main__":
    main()
