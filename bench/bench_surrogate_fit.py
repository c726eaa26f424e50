"""The surrogate fit's kernel: the written-out Matern 5/2 against GPyTorch's
``MaternKernel(nu=2.5)``, each with its backward (what the L-BFGS fit evaluates a few
hundred times), interleaved in one process, and the whole ``fit_surrogate`` on a 7 x 7
paper grid with two episodes per pair.

    .venv/bin/python bench/bench_surrogate_fit.py [--rounds 30]

Results: docs/benchmarks.md ("models/: one place per concern").
"""

from __future__ import annotations

import argparse
import math
import pathlib
import statistics
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from models.surrogate import DTYPE, _matern52, fit_surrogate  # noqa: E402


def kernels(rounds: int, calls: int = 200) -> dict[str, list[float]]:
    """Microseconds per kernel + backward on 49 inputs, per round, for both kernels in turn."""
    from gpytorch.kernels import MaternKernel

    unit = MaternKernel(nu=2.5).to(DTYPE)
    unit.lengthscale = torch.tensor(1.0, dtype=DTYPE)
    unit.requires_grad_(False)
    x = torch.rand(49, 2, dtype=DTYPE, generator=torch.Generator().manual_seed(0))
    both = {"written out": _matern52, "gpytorch": lambda xs: unit.forward(xs, xs)}
    out: dict[str, list[float]] = {name: [] for name in both}
    for _ in range(rounds):
        for name, f in both.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                ls = torch.tensor([0.3, 0.4], dtype=DTYPE, requires_grad=True)
                f(x / ls).sum().backward()
            out[name].append((time.perf_counter() - t0) / calls * 1e6)
    return out


def fit_times(repeats: int) -> list[float]:
    rng = np.random.default_rng(0)
    grid = np.array([(b, t) for b in range(20, 51, 5) for t in range(20, 51, 5)], dtype=float)
    pairs = np.repeat(grid, 2, axis=0)
    truth = -((pairs[:, 0] - 35) ** 2) / 200 - ((pairs[:, 1] - 30) ** 2) / 300
    scores = truth + rng.normal(0, 0.5, len(pairs))
    bounds = {"biceps": [20, 50], "triceps": [20, 50]}
    fit_surrogate(pairs, scores, bounds)  # imports, first use
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fit_surrogate(pairs, scores, bounds)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(1)
    for name, v in kernels(args.rounds).items():
        print(
            f"{name:12s} kernel + backward: median {statistics.median(v):7.1f} us, min {min(v):7.1f} us"
        )
    t = fit_times(max(args.rounds // 2, 3))
    print(
        f"fit_surrogate, 49 pairs x 2 episodes: median {statistics.median(t):.0f} ms, min {min(t):.0f} ms"
    )
    assert math.isfinite(min(t))


if __name__ == "__main__":
    main()
