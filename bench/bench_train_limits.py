"""What the training limits (``models.config`` caps and ``WORK_MAX``, ADR 0017) rest on.

    .venv/bin/python bench/bench_train_limits.py [--steps N]

On the demo patient (49 pairs x 10 episodes x 800 samples, task vertical, one
torch thread, as a job trains), for the shipped defaults and each capped
setting at its cap (or the public code's size): the median seconds of one
training step over ``--steps`` steps (evaluation switched off: eval_interval
at its cap), each as a multiple of the shipped defaults' step measured in the
same run (the machine is shared: compare within a run), the estimated work of
a 3,000-step run (``models.config.estimated_work``) as a share of ``WORK_MAX``,
and the time such a run would take at the measured step time. Then the peak
resident memory of one step at the caps that the work limit still admits for a
few steps. Prints a markdown table and writes bench/out/train_limits.json.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_mqf import demo_episodes  # noqa: E402
from bench.common import machine  # noqa: E402
from models.config import PUBLIC_CODE, WORK_MAX, MQFConfig, estimated_work  # noqa: E402
from models.train import TrainingRun  # noqa: E402

CASES = [
    ("shipped defaults", {}),
    ("public code (3x256, batch 512, sampled max)", dict(PUBLIC_CODE)),
    ("hidden_width 512 (cap)", {"hidden_width": 512}),
    ("hidden_layers 6 (cap)", {"hidden_layers": 6}),
    ("batch_size 1024 (cap)", {"batch_size": 1024}),
    ("batch_size 4096 (the cap before this measurement)", {"batch_size": 4096}),
    ("replicates 10 (cap)", {"replicates": 10}),
    ("fqe_replicates 10 (cap)", {"fqe_replicates": 10}),
    ("legacy (5 replicates, no FQE)", {"reward": "paper", "estimator": "legacy", "replicates": 5}),
]


def step_seconds(eps, over: dict, steps: int) -> float:  # noqa: ANN001
    cfg = MQFConfig.from_overrides(
        {"max_steps": 50_000, "min_steps": 50_000, "eval_interval": 50_000, "log_interval": 1}
        | over,
        limits=False,
    )
    run = TrainingRun(eps, cfg, task="vertical")
    times, last = [], time.perf_counter()
    for i, _ in enumerate(run):
        now = time.perf_counter()
        times.append(now - last)
        last = now
        if i + 1 >= steps + 3:
            break
    return statistics.median(times[3:])  # the first steps warm up


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    eps, source = demo_episodes()
    rows = []
    base = None
    for label, over in CASES:
        t = step_seconds(eps, over, args.steps)
        base = base or t
        cfg = MQFConfig.from_overrides({"max_steps": 3000, **over}, limits=False)
        work = estimated_work(cfg)
        rows.append(
            {
                "case": label,
                "setting": over,
                "step_ms": round(t * 1000, 1),
                "x_default_step": round(t / base, 1),
                "work_3000_steps_share_of_max": round(work / WORK_MAX, 3),
                "minutes_3000_steps": round(3000 * t / 60, 1),
            }
        )
        print(rows[-1], flush=True)
    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    # the widest network with the largest batch (2 + 5 networks): the memory of a step grows
    # about linearly from here with the layers and the networks (not run at all caps at once
    # on the shared machine)
    big = {"hidden_width": 512, "batch_size": 1024, "max_steps": 5}
    assert estimated_work(MQFConfig.from_overrides(big)) <= WORK_MAX
    t_big = step_seconds(eps, big | {"max_steps": 5}, 2)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    out = {
        "machine": machine(),
        "data": source,
        "steps_timed": args.steps,
        "work_max": WORK_MAX,
        "rows": rows,
        "all_caps_at_once": {
            "setting": big,
            "step_s": round(t_big, 2),
            "peak_rss_gib": round(peak, 2),
            "peak_rss_gib_before": round(peak_before, 2),
        },
    }
    print("| case | ms/step | x default | work of 3,000 steps / WORK_MAX | 3,000 steps (min) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(
            f"| {r['case']} | {r['step_ms']} | {r['x_default_step']} | "
            f"{r['work_3000_steps_share_of_max']} | {r['minutes_3000_steps']} |"
        )
    print(out["all_caps_at_once"])
    dest = ROOT / "bench" / "out" / "train_limits.json"
    dest.parent.mkdir(exist_ok=True)
    dest.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
