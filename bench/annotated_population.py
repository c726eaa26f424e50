"""Write a simulated population's annotated lab logs, for ``exotune outcomes-check``.

    .venv/bin/python bench/annotated_population.py --seed 202 --profiles 8 --episodes 1 --out DIR

One file per simulated user and task (``models.simulator.sample_population``), the
paper's 7 x 7 grid with ``--episodes`` episodes a pair and the lab annotations
(``annotate=True``), in the annotated lab log layout
(``backend.ingest.writers.to_annotated_lab_csv``).  Then:
``exotune outcomes-check DIR``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backend.ingest.writers import to_annotated_lab_csv  # noqa: E402
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--profiles", type=int, default=8)
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for prof in sample_population(args.profiles, args.seed):
        for task in ("vertical", "horizontal"):
            eps = simulate_episodes(
                task, paper_grid(), profile=prof, episodes_per_pair=args.episodes,
                duration_s=args.duration, seed=args.seed + 20_000, annotate=True,
            )  # fmt: skip
            path = out / f"{prof.name}-{task}.csv"
            path.write_bytes(to_annotated_lab_csv(eps))
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
