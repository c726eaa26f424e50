"""Time of ``fit_surrogate`` (the hyperparameters' L-BFGS fit, where the kernel is evaluated
hundreds of times) on a 7 x 7 paper grid with two episodes per pair, median of repeats.

    .venv/bin/python bench/bench_surrogate_fit.py [--repeats 15]

Run it in two checkouts in turn to compare kernels (docs/benchmarks.md, "models/: one
place per concern").
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

sys.path.insert(0, str(pathlib.Path.cwd()))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from models.surrogate import fit_surrogate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    grid = np.array([(b, t) for b in range(20, 51, 5) for t in range(20, 51, 5)], dtype=float)
    pairs = np.repeat(grid, 2, axis=0)
    truth = -((pairs[:, 0] - 35) ** 2) / 200 - ((pairs[:, 1] - 30) ** 2) / 300
    scores = truth + rng.normal(0, 0.5, len(pairs))
    bounds = {"biceps": [20, 50], "triceps": [20, 50]}
    fit_surrogate(pairs, scores, bounds)  # imports, first use
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        s = fit_surrogate(pairs, scores, bounds)
        times.append(time.perf_counter() - t0)
    print(
        f"fit_surrogate 49 pairs x 2 episodes: median {statistics.median(times) * 1e3:.1f} ms "
        f"(min {min(times) * 1e3:.1f}, {args.repeats} repeats); lengthscale {s.hyper.lengthscale}"
    )


if __name__ == "__main__":
    main()
